"""A Bosch BNO055 IMU on a serial port (UART mode, 115200 8N1), and an emulated one on a pty.

The BNO055 fuses its gyro, accelerometer and magnetometer on chip (NDOF mode) and reports the
orientation as a quaternion. UART protocol (datasheet section 4.7): a read is
[0xAA, 0x01, register, length], answered [0xBB, length, data...] or [0xEE, status]; a write is
[0xAA, 0x00, register, length, data...], answered [0xEE, 0x01]. One read of 32 bytes from
ACC_DATA (0x08) returns acceleration, magnetic field, gyro, Euler angles and the quaternion.
Units as set here: acceleration 1/100 m/s^2 (gravity included: the specific force), gyro 1/900
rad/s, quaternion 1/16384.
"""

from __future__ import annotations

import os
import threading
import time
import tty

import numpy as np

CHIP_ID = 0xA0
REG_CHIP_ID = 0x00
REG_ACC_DATA = 0x08  # acc [3] int16, mag [3], gyro [3], euler [3], quaternion w x y z [4]
BURST = 32
REG_UNIT_SEL = 0x3B
UNITS_RAD_S_M_S2 = 0x02  # gyro in rad/s, acceleration in m/s^2, Celsius, Windows orientation
REG_OPR_MODE = 0x3D
MODE_CONFIG, MODE_NDOF = 0x00, 0x0C
ACC_SCALE, GYRO_SCALE, QUAT_SCALE = 1 / 100, 1 / 900, 1 / 16384
READ_OK, STATUS = 0xBB, 0xEE
WRITE_SUCCESS = 0x01
STATUS_TEXT = {
  0x01: "write success",
  0x03: "write fail",
  0x04: "regmap invalid address",
  0x05: "regmap write disabled",
  0x06: "wrong start byte",
  0x07: "bus over run",
  0x08: "max length error",
  0x09: "min length error",
  0x0A: "receive character timeout",
}


def decode(data: bytes):
  """(quat [4] w x y z, gyro [3] rad/s, acc [3] m/s^2) from a 32-byte burst from ACC_DATA."""
  raw = np.frombuffer(bytes(data), "<i2").astype(float)
  acc, gyro, quat = raw[0:3] * ACC_SCALE, raw[6:9] * GYRO_SCALE, raw[12:16] * QUAT_SCALE
  return quat, gyro, acc


def encode(quat, gyro, acc) -> bytes:
  """The burst a BNO055 sends for these values (the magnetometer and Euler fields zero)."""
  q = lambda values, scale: np.clip(np.round(np.asarray(values, float) / scale), -32768, 32767)
  raw = np.zeros(16)
  raw[0:3], raw[6:9], raw[12:16] = q(acc, ACC_SCALE), q(gyro, GYRO_SCALE), q(quat, QUAT_SCALE)
  return raw.astype("<i2").tobytes()


class Bno055Imu:
  """The driver: `read()` -> (quat [4], gyro [3], acc [3], stamp s). The BNO055 has no sample
  clock to read, so the stamp is the host's time at the reply."""

  def __init__(self, port_name: str, baudrate: int = 115200, timeout_s: float = 0.02, tries: int = 3):
    import serial

    self.tries = tries
    try:
      self._serial = serial.Serial(port_name, baudrate, timeout=timeout_s)
    except (serial.SerialException, OSError) as e:
      raise ConnectionError(f"BNO055: cannot open {port_name}: {e}") from e
    self.port_name = port_name
    chip = self._read(REG_CHIP_ID, 1)[0]
    if chip != CHIP_ID:
      raise ConnectionError(f"BNO055 on {port_name}: chip id {chip:#04x}, expected {CHIP_ID:#04x}")
    self._write(REG_OPR_MODE, MODE_CONFIG)
    self._write(REG_UNIT_SEL, UNITS_RAD_S_M_S2)
    self._write(REG_OPR_MODE, MODE_NDOF)

  def _transact(self, request: bytes, reply_len: int | None) -> bytes:
    last = "no reply"
    for _ in range(self.tries):
      self._serial.reset_input_buffer()
      self._serial.write(request)
      head = self._serial.read(2)
      if len(head) < 2:
        last = "no reply (timeout)"
        continue
      if head[0] == STATUS:
        if head[1] == WRITE_SUCCESS and reply_len is None:
          return b""
        last = f"status {head[1]:#04x} ({STATUS_TEXT.get(head[1], 'unknown')})"
        continue
      if head[0] == READ_OK and reply_len is not None and head[1] == reply_len:
        data = self._serial.read(reply_len)
        if len(data) == reply_len:
          return data
        last = f"short reply ({len(data)} of {reply_len} bytes)"
        continue
      last = f"unexpected reply {head.hex()}"
    raise ConnectionError(f"BNO055 on {self.port_name}: {last}")

  def _read(self, register: int, length: int) -> bytes:
    return self._transact(bytes([0xAA, 0x01, register, length]), length)

  def _write(self, register: int, value: int) -> None:
    self._transact(bytes([0xAA, 0x00, register, 1, value]), None)

  def read(self):
    quat, gyro, acc = decode(self._read(REG_ACC_DATA, BURST))
    return quat, gyro, acc, time.perf_counter()

  def close(self) -> None:
    self._serial.close()


class Bno055Emulator:
  """A BNO055 in UART mode on a pseudo-terminal, answering from `source()` -> (quat, gyro, acc)
  (e.g. a `SimBackend`'s IMU). `port_name` is the device end to open. `drop_next(n)`: the next n
  requests get no reply."""

  def __init__(self, source):
    self._source = source
    self._master, slave = os.openpty()
    tty.setraw(slave)
    self.port_name = os.ttyname(slave)
    self._slave = slave
    self.registers = bytearray(128)
    self.registers[REG_CHIP_ID] = CHIP_ID
    self._drop = 0
    self._stop = threading.Event()
    self._thread = threading.Thread(target=self._serve, daemon=True)
    self._thread.start()

  def drop_next(self, count: int = 1) -> None:
    self._drop = count

  def _serve(self) -> None:
    import select

    buf = b""
    while not self._stop.is_set():
      ready, _, _ = select.select([self._master], [], [], 0.05)
      if not ready:
        continue
      try:
        buf += os.read(self._master, 256)
      except OSError:
        return
      while len(buf) >= 4:
        if buf[0] != 0xAA:
          os.write(self._master, bytes([STATUS, 0x06]))
          buf = buf[1:]
          continue
        write, register, length = buf[1] == 0x00, buf[2], buf[3]
        need = 4 + (length if write else 0)
        if len(buf) < need:
          break
        payload, buf = buf[4:need], buf[need:]
        if self._drop:
          self._drop -= 1
          continue
        if write:
          self.registers[register : register + length] = payload
          os.write(self._master, bytes([STATUS, WRITE_SUCCESS]))
        elif register == REG_ACC_DATA and length == BURST:
          os.write(self._master, bytes([READ_OK, BURST]) + encode(*self._source()))
        elif register + length <= len(self.registers):
          os.write(self._master, bytes([READ_OK, length]) + bytes(self.registers[register : register + length]))
        else:
          os.write(self._master, bytes([STATUS, 0x04]))

  def close(self) -> None:
    self._stop.set()
    self._thread.join(timeout=1)
    os.close(self._master)
    os.close(self._slave)
