"""The `dynamixel` backend: the real servos through `dynamixel-sdk`, Protocol 2.0.

Per joint, a robot config gives the servo ID, the tick offset of the joint's zero, and the
direction. Hips: rad = dir * (ticks - 2048 - offset) * 2 pi / 4096. Slides (rack and pinion):
the same angle times the pinion radius. Present velocity is in 0.229 rpm units.

Setup, per servo: ping and model check, torque off, return delay 0, operating mode 3
(position), profile velocity; then a pre-flight check of all (the pose inside the joint ranges,
goals set to it) and torque on. The Bus Watchdog is armed at the first command.
Each period: one sync read of present velocity + position (address 128, 8 bytes) and one sync
write of goal positions (address 116, 4 bytes). A failed read or a servo's alert bit is reported
as a fault in the Measurement, which the loop turns into its safe state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
import pathlib
import time

import mujoco
import numpy as np

from tars3d_mjx import constants as c
from tars3d_mjx.runtime import dxl_protocol as dxl
from tars3d_mjx.runtime.sim import Measurement

TICKS_PER_REV = 4096
CENTER_TICK = 2048
VELOCITY_UNIT_RAD_S = 0.229 * 2 * math.pi / 60
MAX_SERVO_ID = 252  # 253 is reserved, 254 the broadcast ID
IMU_KINDS = ("bus", "bno055")
BAUDRATES = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)  # the XL430's


@dataclass
class RobotConfig:
  """Servo IDs, zero offsets (ticks) and directions (+-1) in actuator order, and bus settings."""

  ids: tuple = (1, 2, 3, 4, 5, 6, 7)
  offsets: tuple = (0, 0, 0, 0, 0, 0, 0)
  directions: tuple = (1, 1, 1, 1, 1, 1, 1)
  baudrate: int = 1_000_000
  profile_velocity: int = 0  # 0: the servo's maximum; the loop rate-limits the targets itself
  # USB-serial adapters are set to a low latency timer (1-2 ms) for 100 Hz control; the SDK
  # assumes 16 ms and would wait ~34 ms for a lost reply, longer than a control period. At 2 ms a
  # lost reply is noticed after ~6 ms.
  latency_timer_ms: float = 2.0
  # The servos' Bus Watchdog (20 ms units; 0: off): a servo that hears nothing from the host for
  # this long stops where it is, so a crashed host or a cut cable cannot leave it chasing a goal.
  watchdog_ms: int = 100
  # Health, read every health_period_s: the servos' Hardware Error Status, input voltage and
  # temperature. Outside these limits the period is a fault (the loop's safe state). 3S LiPo:
  # 11.1 V nominal, 9.6 V empty; the XL430 shuts down at 72 deg C.
  health_period_s: float = 0.5
  min_voltage_v: float = 9.6
  max_voltage_v: float = 12.6
  max_temperature_c: float = 70.0
  # Pre-flight: how far outside the robot's joint ranges, as a fraction of each range, the pose
  # read before torque-on may be (encoder noise at the end stops) before the start is refused.
  preflight_margin: float = 0.05
  # The IMU: "bus", a device on the servo bus (imu_id, imu_address; as on a Robotis OpenCR), or
  # "bno055", a Bosch BNO055 on its own serial port (imu_port) in UART mode.
  imu: str = "bus"
  imu_id: int = 200
  imu_address: int = 100
  imu_port: str = ""
  # The IMU's mounting on L1: body axis i is imu_signs[i] x IMU axis imu_axes[i] (a rotation:
  # a permutation with signs of determinant +1). The default: the IMU's axes are L1's.
  imu_axes: tuple = (0, 1, 2)
  imu_signs: tuple = (1, 1, 1)

  def __post_init__(self):
    """Every field checked: one line naming the field, the bad value and what is valid."""
    n = len(c.ACTUATED_JOINTS)
    is_int = lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool)
    for name in ("ids", "offsets", "directions"):
      value = getattr(self, name)
      if not isinstance(value, (tuple, list)) or len(value) != n or not all(is_int(v) for v in value):
        raise ValueError(f"robot config {name} = {value!r}: needs {n} integers ({', '.join(c.ACTUATED_JOINTS)})")
    bad = [i for i in self.ids if not 0 <= i <= MAX_SERVO_ID]
    if bad:
      raise ValueError(f"robot config ids: {bad} outside the servo IDs 0-{MAX_SERVO_ID}")
    if len(set(self.ids)) != n:
      raise ValueError(f"robot config ids = {list(self.ids)}: each servo needs its own ID")
    bad = [o for o in self.offsets if abs(o) >= TICKS_PER_REV // 2]
    if bad:
      raise ValueError(f"robot config offsets: {bad} ticks; a zero offset is under half a turn (|offset| < 2048)")
    bad = [d for d in self.directions if d not in (1, -1)]
    if bad:
      raise ValueError(f"robot config directions: {bad}; each direction is 1 or -1")
    if not is_int(self.baudrate) or self.baudrate not in BAUDRATES:
      raise ValueError(f"robot config baudrate = {self.baudrate!r}; valid: {', '.join(map(str, BAUDRATES))}")
    if not is_int(self.profile_velocity) or not 0 <= self.profile_velocity <= 32767:
      raise ValueError(f"robot config profile_velocity = {self.profile_velocity!r}: an integer 0-32767 (0: maximum)")
    number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    latency = self.latency_timer_ms
    if not number(latency) or not 0 < latency <= 16:
      raise ValueError(f"robot config latency_timer_ms = {latency!r}: a number of ms in (0, 16]")
    if not is_int(self.watchdog_ms) or not 0 <= self.watchdog_ms <= 127 * 20 or self.watchdog_ms % 20:
      raise ValueError(f"robot config watchdog_ms = {self.watchdog_ms!r}: 0 (off) or a multiple of 20 up to 2540")
    for name, low, high in (
      ("health_period_s", 0.01, 60.0),
      ("min_voltage_v", 5.0, 16.0),
      ("max_voltage_v", 5.0, 16.0),
      ("max_temperature_c", 20.0, 80.0),
      ("preflight_margin", 0.0, 0.5),
    ):
      value = getattr(self, name)
      if not number(value) or not low <= value <= high:
        raise ValueError(f"robot config {name} = {value!r}: a number in [{low:g}, {high:g}]")
    if self.imu not in IMU_KINDS:
      raise ValueError(f"robot config imu = {self.imu!r}; valid: {', '.join(IMU_KINDS)}")
    if not is_int(self.imu_id) or not 0 <= self.imu_id <= MAX_SERVO_ID or self.imu_id in self.ids:
      raise ValueError(f"robot config imu_id = {self.imu_id!r}: a bus ID 0-{MAX_SERVO_ID} that no servo uses")
    if self.imu == "bno055" and not (isinstance(self.imu_port, str) and self.imu_port):
      raise ValueError("robot config imu = 'bno055' needs imu_port, the IMU's serial device (e.g. /dev/ttyUSB1)")
    axes, signs = tuple(self.imu_axes), tuple(self.imu_signs)
    if sorted(axes) != [0, 1, 2] or any(s not in (1, -1) for s in signs) or len(signs) != 3:
      raise ValueError(
        f"robot config imu_axes = {list(axes)}, imu_signs = {list(signs)}: a permutation of 0, 1, 2 and three signs +-1"
      )
    if round(np.linalg.det(self.imu_rotation())) != 1:
      raise ValueError(
        f"robot config imu_axes = {list(axes)}, imu_signs = {list(signs)} mirror the axes (determinant -1); "
        "flip one sign to make it a rotation"
      )
    if self.min_voltage_v >= self.max_voltage_v:
      raise ValueError(
        f"robot config min_voltage_v {self.min_voltage_v} must be below max_voltage_v {self.max_voltage_v}"
      )

  @classmethod
  def load(cls, path) -> "RobotConfig":
    try:
      data = json.loads(pathlib.Path(path).read_text())
    except json.JSONDecodeError as e:
      raise ValueError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict):
      raise ValueError(f"{path}: a robot config is a JSON object of {sorted(cls.__dataclass_fields__)}")
    valid = set(cls.__dataclass_fields__)
    data = {k: v for k, v in data.items() if not k.startswith("_")}  # "_..." keys are comments
    bad = set(data) - valid
    if bad:
      raise ValueError(f"unknown robot config keys {sorted(bad)}; valid keys: {sorted(valid)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

  def imu_rotation(self) -> np.ndarray:
    """R [3, 3] with v_L1 = R v_imu (the IMU's mounting)."""
    rot = np.zeros((3, 3))
    for i, (axis, sign) in enumerate(zip(self.imu_axes, self.imu_signs)):
      rot[i, axis] = sign
    return rot

  def scale(self):
    """Joint units per servo radian: 1 on the hips, the pinion radius (m/rad) on the slides."""
    n_hips = len(c.HIP_JOINTS)
    return np.array([1.0] * n_hips + [c.PINION_RADIUS_M] * (len(c.ACTUATED_JOINTS) - n_hips))

  def to_ticks(self, joint) -> np.ndarray:
    angle = np.asarray(joint, float) / self.scale()
    return np.round(
      np.asarray(self.directions) * angle * TICKS_PER_REV / (2 * math.pi) + CENTER_TICK + np.asarray(self.offsets)
    ).astype(np.int64)

  def from_ticks(self, ticks) -> np.ndarray:
    angle = (np.asarray(ticks, float) - CENTER_TICK - np.asarray(self.offsets)) * 2 * math.pi / TICKS_PER_REV
    return np.asarray(self.directions) * angle * self.scale()

  def from_velocity_units(self, units) -> np.ndarray:
    return np.asarray(self.directions) * np.asarray(units, float) * VELOCITY_UNIT_RAD_S * self.scale()


def _signed32(raw: int) -> int:
  return raw - (1 << 32) if raw & 0x80000000 else raw


class BusImu:
  """An IMU on the Dynamixel bus (as on a Robotis OpenCR): 10 float32 (quaternion w x y z,
  gyro, accelerometer) then a uint32 stamp in ms, read in one instruction."""

  def __init__(self, dxl_id: int = 200, address: int = 100):
    self.dxl_id, self.address = dxl_id, address
    self.backend = None

  def read(self):
    b = self.backend
    data, result, error = b.packet.readTxRx(b.port, self.dxl_id, self.address, 44)
    if result != b.sdk.COMM_SUCCESS:
      raise ConnectionError(f"IMU {self.dxl_id}: {b.describe(result)}")
    if error & dxl.ERR_ALERT:
      raise ConnectionError(f"IMU {self.dxl_id} hardware error (status error byte {error:#04x})")
    values = np.frombuffer(bytes(data[:40]), "<f4").astype(float)
    stamp_ms = int.from_bytes(bytes(data[40:44]), "little")
    return values[0:4], values[4:7], values[7:10], stamp_ms * 1e-3


PING_TRIES = 3
# A silence of this fraction of the watchdog period is checked against the servos' watchdog
# register before the next read: the servos' clocks and ours are not the same clock.
WATCHDOG_CHECK_FRACTION = 0.8


def make_imu(config: RobotConfig):
  """The IMU driver a robot config names."""
  if config.imu == "bno055":
    from tars3d_mjx.runtime.bno055 import Bno055Imu

    return Bno055Imu(config.imu_port)
  return BusImu(config.imu_id, config.imu_address)


@dataclass
class DynamixelBackend:
  port_name: str
  config: RobotConfig = field(default_factory=RobotConfig)
  imu: object = None  # .read() -> (quat [4], gyro [3], acc [3], stamp s on the IMU's clock)

  def __post_init__(self):
    import dynamixel_sdk as sdk
    from dynamixel_sdk import port_handler

    port_handler.LATENCY_TIMER = self.config.latency_timer_ms  # see RobotConfig.latency_timer_ms
    self.sdk = sdk
    self.port = sdk.PortHandler(self.port_name)
    self.packet = sdk.PacketHandler(2.0)
    try:
      opened = self.port.openPort() and self.port.setBaudRate(self.config.baudrate)
    except Exception as e:  # pyserial raises SerialException for a missing or busy device
      raise ConnectionError(f"cannot open {self.port_name} at {self.config.baudrate} baud: {e}") from e
    if not opened:
      raise ConnectionError(f"cannot open {self.port_name} at {self.config.baudrate} baud")
    self._mount = self.config.imu_rotation()
    self._mount_quat = np.zeros(4)
    mujoco.mju_mat2Quat(self._mount_quat, self._mount.T.reshape(-1))  # imu_R_body
    try:
      for dxl_id in self.config.ids:
        self._set_up(dxl_id)
      self._preflight()
      self._start_imu()  # before torque-on: a missing IMU leaves the servos limp
      for dxl_id in self.config.ids:
        self._write(dxl_id, dxl.ADDR_TORQUE_ENABLE, 1, 1)
    except BaseException:
      self.torque_off()  # a set-up that fails midway leaves no servo torqued, and the port closed
      self.close()
      raise
    self._health_every = max(1, round(self.config.health_period_s / c.CONTROL_DT_S))
    self._reads = 0
    self._watchdog_armed = False
    self._last_instruction_s = time.perf_counter()
    self._longest_silence_s = 0.0  # between two instructions, since the last watchdog check
    self._writer = sdk.GroupSyncWrite(self.port, self.packet, dxl.ADDR_GOAL_POSITION, 4)

  def _start_imu(self) -> None:
    """Connect the IMU and take its first reading (PING_TRIES tries, as a servo's set-up
    gets), which aligns its clock with ours."""
    if self.imu is None:
      self.imu = make_imu(self.config)
    if hasattr(self.imu, "backend"):
      self.imu.backend = self
    for attempt in range(PING_TRIES):
      try:
        _, _, _, stamp = self.imu.read()
        break
      except ConnectionError as e:
        if attempt == PING_TRIES - 1:
          raise ConnectionError(f"set-up: no reading from the IMU in {PING_TRIES} tries: {e}") from e
    self._t0 = time.perf_counter()
    self._imu_t0 = stamp  # the IMU's clock, aligned to ours at start

  def _write(self, dxl_id: int, addr: int, size: int, value: int) -> None:
    """One acknowledged write, with PING_TRIES tries (a servo just powered up, or a bus emulator
    on a loaded machine, can miss one packet)."""
    write = self.packet.write1ByteTxRx if size == 1 else self.packet.write4ByteTxRx
    for _ in range(PING_TRIES):
      result, error = write(self.port, dxl_id, addr, value)
      if result == self.sdk.COMM_SUCCESS and not error:
        return
    raise ConnectionError(
      f"servo {dxl_id}: setup write to {addr} failed ({self.packet.getTxRxResult(result)}, error {error})"
    )

  def _set_up(self, dxl_id: int) -> None:
    """Ping one servo and check its model; then torque off, no return delay, position mode,
    profile velocity. Torque comes on only after the pre-flight check of all servos."""
    sdk = self.sdk
    for _ in range(PING_TRIES):
      model, result, error = self.packet.ping(self.port, dxl_id)
      if result == sdk.COMM_SUCCESS:
        break
    if result != sdk.COMM_SUCCESS:
      raise ConnectionError(f"servo {dxl_id} does not answer on {self.port_name}: {self.packet.getTxRxResult(result)}")
    if model != dxl.MODEL_NUMBER_XL430:
      raise ConnectionError(f"servo {dxl_id} is model {model}, not an XL430 ({dxl.MODEL_NUMBER_XL430})")
    for addr, size, value in (
      (dxl.ADDR_TORQUE_ENABLE, 1, 0),
      (dxl.ADDR_RETURN_DELAY_TIME, 1, 0),
      (dxl.ADDR_OPERATING_MODE, 1, dxl.POSITION_MODE),
      (dxl.ADDR_PROFILE_VELOCITY, 4, self.config.profile_velocity),
    ):
      self._write(dxl_id, addr, size, value)

  def _preflight(self) -> None:
    """Before torque-on: the pose read from every servo lies inside the robot's joint ranges
    (within preflight_margin), and each goal is set to where the servo is, so that torque-on
    holds the pose instead of jumping to an old goal."""
    from tars3d_mjx.spec import robot_limits

    ticks = []
    for dxl_id in self.config.ids:
      for _ in range(PING_TRIES):
        raw, result, error = self.packet.read4ByteTxRx(self.port, dxl_id, dxl.ADDR_PRESENT_POSITION)
        if result == self.sdk.COMM_SUCCESS:
          break
      if result != self.sdk.COMM_SUCCESS:
        raise ConnectionError(f"pre-flight: servo {dxl_id} position unread ({self.packet.getTxRxResult(result)})")
      ticks.append(_signed32(raw))
    pose = self.config.from_ticks(ticks)
    limits = robot_limits()
    margin = self.config.preflight_margin * (limits.high - limits.low)
    outside = (pose < limits.low - margin) | (pose > limits.high + margin)
    if np.any(outside):
      i = int(np.argmax(outside))
      raise ConnectionError(
        f"pre-flight: {c.ACTUATED_JOINTS[i]} (servo {self.config.ids[i]}) reads {pose[i]:.3f}, outside its range "
        f"[{limits.low[i]:.3f}, {limits.high[i]:.3f}]: check the robot's pose and robot.json's offsets and directions"
      )
    for dxl_id, tick in zip(self.config.ids, ticks):
      self._write(dxl_id, dxl.ADDR_GOAL_POSITION, 4, tick & 0xFFFFFFFF)

  def arm_watchdog(self) -> None:
    """Set the servos' Bus Watchdog (cleared first: a fired one reads -1 and ignores goals)."""
    period = self.config.watchdog_ms // 20
    for value in (0, period) if period else (0,):
      for dxl_id in self.config.ids:
        self._write(dxl_id, dxl.ADDR_BUS_WATCHDOG, 1, value)
    self._watchdog_armed = True

  def _sync_read(self, addr: int, size: int) -> tuple[list, str]:
    """(data per servo, fault): one sync read of `size` bytes at `addr` from every servo, tried
    PING_TRIES times (a low-rate read: a late reply is worth another try, not a fault)."""
    ids = list(self.config.ids)
    for _ in range(PING_TRIES):
      fault, out = "", []
      # Replies carry no address: a late one still in the buffer would be read as this one's.
      self.port.clearPort()
      result = self.packet.syncReadTx(self.port, addr, size, ids, len(ids), False)
      if result != self.sdk.COMM_SUCCESS:
        fault = f"sync read send failed: {self.describe(result)}"
        continue
      for dxl_id in ids:
        data, result, error = self.packet.readRx(self.port, dxl_id, size)
        if result != self.sdk.COMM_SUCCESS:
          fault = f"servo {dxl_id}: {self.describe(result)}"
          break
        out.append(bytes(data[:size]))
      if not fault:
        return out, ""
      self.port.clearPort()  # a late reply of this try must not be read as the next one's
    return [], fault

  def health(self) -> str:
    """'' if every servo is healthy, else the first problem: a hardware error, the input
    voltage or the temperature outside the configured limits, or an unread servo. Two sync
    reads (Hardware Error Status; voltage and temperature), a few hundred microseconds each."""
    cfg = self.config
    errors, fault = self._sync_read(dxl.ADDR_HARDWARE_ERROR, 1)
    if fault:
      return f"health: {fault}"
    supply, fault = self._sync_read(dxl.ADDR_PRESENT_INPUT_VOLTAGE, 3)
    if fault:
      return f"health: {fault}"
    for dxl_id, error_bits, data in zip(cfg.ids, errors, supply):
      if error_bits[0]:
        return f"servo {dxl_id} hardware error status {error_bits[0]:#04x}"
      volts, celsius = (data[0] | (data[1] << 8)) / 10, data[2]
      if not cfg.min_voltage_v <= volts <= cfg.max_voltage_v:
        return f"servo {dxl_id} input {volts:.1f} V outside [{cfg.min_voltage_v:g}, {cfg.max_voltage_v:g}] V"
      if celsius > cfg.max_temperature_c:
        return f"servo {dxl_id} at {celsius} deg C, above {cfg.max_temperature_c:g}"
    return ""

  def describe(self, result: int) -> str:
    """The SDK's text for a communication result, naming a corrupted reply as a CRC error."""
    text = self.packet.getTxRxResult(result)
    if result == self.sdk.COMM_RX_CORRUPT:
      text += " (CRC or framing error)"
    return text

  def _watchdog_check(self) -> str:
    """'' unless the host was silent, since the last check, long enough for the Bus Watchdog
    to fire (a stalled process, a slow disk write): then the servos that stopped are named and
    the watchdog is re-armed, since a fired servo ignores every goal until it is. The check
    reads the servos' watchdog register, so a silence just short of the period costs one sync
    read, not a fault."""
    self._instruction_sent()  # the silence up to this read counts too
    silent_s, self._longest_silence_s = self._longest_silence_s, 0.0
    period_s = self.config.watchdog_ms / 1e3
    if not (self._watchdog_armed and period_s) or silent_s < WATCHDOG_CHECK_FRACTION * period_s:
      return ""
    values, fault = self._sync_read(dxl.ADDR_BUS_WATCHDOG, 1)
    if fault:
      return f"bus watchdog unread after {1e3 * silent_s:.0f} ms of silence: {fault}"
    fired = [i for i, v in zip(self.config.ids, values) if v[0] == dxl.WATCHDOG_FIRED]
    if not fired:
      return ""
    self.arm_watchdog()
    return (
      f"bus watchdog fired on servos {fired}: the host was silent {1e3 * silent_s:.0f} ms "
      f"(watchdog {self.config.watchdog_ms} ms); re-armed"
    )

  def _instruction_sent(self) -> None:
    now = time.perf_counter()
    self._longest_silence_s = max(self._longest_silence_s, now - self._last_instruction_s)
    self._last_instruction_s = now

  def read(self) -> Measurement:
    try:
      return self._read()
    finally:
      self._instruction_sent()

  def _unread(self, fault: str) -> Measurement:
    """A failed reading (ok=False) stamped now, naming its fault."""
    n = len(self.config.ids)
    t = time.perf_counter() - self._t0
    return Measurement(
      t, np.zeros(n), np.zeros(n), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3), ok=False, fault=fault
    )

  def _read(self) -> Measurement:
    sdk = self.sdk
    self._reads += 1
    stopped = self._watchdog_check()
    if stopped:
      return self._unread(stopped)
    if self._reads % self._health_every == 0:
      problem = self.health()
      if problem:
        return self._unread(problem)
    t = time.perf_counter() - self._t0
    try:
      quat, gyro, acc, stamp = self.imu.read()
    except ConnectionError as e:
      return self._unread(str(e))
    stamp = stamp - self._imu_t0  # seconds since start, on the IMU's clock
    quat, gyro, acc = self._imu_to_body(quat, gyro, acc)
    ids = self.config.ids
    params = list(ids)
    fault, vel, pos = "", [], []
    result = self.packet.syncReadTx(self.port, dxl.ADDR_PRESENT_VELOCITY, 8, params, len(params), False)
    if result != sdk.COMM_SUCCESS:
      fault = f"sync read send failed: {self.describe(result)}"
    for dxl_id in ids if not fault else ():
      data, result, error = self.packet.readRx(self.port, dxl_id, 8)
      if result != sdk.COMM_SUCCESS:
        fault = f"servo {dxl_id}: {self.describe(result)}"
        break
      if error & dxl.ERR_ALERT:
        fault = f"servo {dxl_id} hardware error (status error byte {error:#04x})"
        break
      vel.append(_signed32(int.from_bytes(bytes(data[0:4]), "little")))
      pos.append(_signed32(int.from_bytes(bytes(data[4:8]), "little")))
    if fault:
      n = len(ids)
      return Measurement(
        t,
        np.zeros(n),
        np.zeros(n),
        np.asarray(quat),
        np.asarray(gyro),
        np.asarray(acc),
        imu_stamp_s=stamp,
        ok=False,
        fault=fault,
      )
    return Measurement(
      t,
      self.config.from_ticks(pos),
      self.config.from_velocity_units(vel),
      np.asarray(quat),
      np.asarray(gyro),
      np.asarray(acc),
      imu_stamp_s=stamp,
    )

  def _imu_to_body(self, quat, gyro, acc):
    """IMU readings in L1's frame: vectors turned by the mounting, the orientation composed with it."""
    if np.array_equal(self._mount, np.eye(3)):
      return quat, gyro, acc
    body_quat = np.zeros(4)
    mujoco.mju_mulQuat(body_quat, np.asarray(quat, float), self._mount_quat)
    return body_quat, self._mount @ np.asarray(gyro, float), self._mount @ np.asarray(acc, float)

  def write(self, targets) -> None:
    if not self._watchdog_armed:
      self.arm_watchdog()  # at the first command: the watchdog runs from the loop's start
    self._writer.clearParam()
    for dxl_id, tick in zip(self.config.ids, self.config.to_ticks(targets)):
      self._writer.addParam(dxl_id, list(int(tick).to_bytes(4, "little", signed=True)))
    self._instruction_sent()  # the silence ends as this packet goes out
    self._writer.txPacket()

  def torque_off(self) -> None:
    for dxl_id in self.config.ids:
      self.packet.write1ByteTxOnly(self.port, dxl_id, dxl.ADDR_TORQUE_ENABLE, 0)

  def close(self) -> None:
    self.port.closePort()
