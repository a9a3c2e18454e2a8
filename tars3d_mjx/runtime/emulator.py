"""A digital twin of the servo bus: a Protocol 2.0 chain of XL430 servos on a pseudo-terminal,
backed by the MuJoCo `sim` backend, so the `dynamixel` backend runs end to end through the real
dynamixel-sdk without hardware.

The bus runs in its own process (like real servos, it answers while the controller computes).
Supports ping, read, write, sync read and sync write, status error bits and byte stuffing. The
sim advances one control period each time goal positions arrive (lockstep with the loop). The
IMU is a device on the same bus (ID `IMU_ID`, as on a Robotis OpenCR board): quaternion, gyro
and accelerometer as float32 from `IMU_ADDR`, then a uint32 millisecond stamp.
Faults: `inject(kind, count)` with kind in FAULTS: a dropped reply, a corrupted CRC, a
hardware error (overload), added latency, a frozen IMU, lost instruction packets, or a
disconnect (no packet in or out for `count` control periods).

As an XL430 does: a hardware error latches (the alert bit on every reply, Hardware Error Status
set) and drops that servo's torque until a reboot; a corrupted or lost instruction has no effect;
the Bus Watchdog (address 98, 20 ms units) stops a torqued servo that hears no instruction for
that long: it writes -1 there and ignores goal positions until the host clears it. Input voltage
and temperature are reported at 144 and 146 (`set_health`).
"""

from __future__ import annotations

import os
import select
import time
import tty

import numpy as np

from tars3d_mjx.runtime import dxl_protocol as dxl
from tars3d_mjx.runtime.dynamixel import VELOCITY_UNIT_RAD_S, RobotConfig

FAULTS = ("drop", "crc", "hardware_error", "latency", "stale_imu", "lose_instruction", "disconnect")
MODEL_NUMBER_XL430 = dxl.MODEL_NUMBER_XL430
FIRMWARE_ADDR, FIRMWARE_VERSION = 6, 46  # an XL430's firmware version register
IMU_ID = 200
IMU_ADDR = 100
IMU_BYTES = 44  # 10 float32 + uint32 stamp


class _Bus:
  """The emulator's state, living in the emulator process."""

  def __init__(self, sim, config: RobotConfig, master: int, latency_s: float):
    self.sim = sim
    self.config = config or RobotConfig()
    self.tables = {i: bytearray(256) for i in self.config.ids}
    for table in self.tables.values():
      table[0:2] = MODEL_NUMBER_XL430.to_bytes(2, "little")
      table[FIRMWARE_ADDR] = FIRMWARE_VERSION
    self.tables[IMU_ID] = bytearray(256)
    self._index = {dxl_id: k for k, dxl_id in enumerate(self.config.ids)}
    self._master = master
    self.faults: dict[str, int] = {}
    self._latency_s = latency_s
    self._t0 = time.perf_counter()
    self._imu_ms = 0
    self.latched: set[int] = set()  # servos with a latched hardware error
    self._heard = time.perf_counter()  # when the last instruction arrived
    self._silent_until = 0.0  # a disconnect: nothing in or out before this time
    self.set_health(12.0, 35)

  def set_health(self, voltage_v: float, temperature_c: int) -> None:
    for dxl_id in self.config.ids:
      t = self.tables[dxl_id]
      t[dxl.ADDR_PRESENT_INPUT_VOLTAGE : dxl.ADDR_PRESENT_INPUT_VOLTAGE + 2] = int(round(voltage_v * 10)).to_bytes(
        2, "little"
      )
      t[dxl.ADDR_PRESENT_TEMPERATURE] = int(temperature_c)

  def check_watchdog(self) -> None:
    """Stop every torqued servo whose watchdog is set when no instruction came for that long."""
    quiet = time.perf_counter() - self._heard
    for dxl_id in self.config.ids:
      t = self.tables[dxl_id]
      period = t[dxl.ADDR_BUS_WATCHDOG]
      if 0 < period < dxl.WATCHDOG_FIRED and t[dxl.ADDR_TORQUE_ENABLE] and quiet > period * dxl.WATCHDOG_UNIT_S:
        t[dxl.ADDR_BUS_WATCHDOG] = dxl.WATCHDOG_FIRED
        self._refresh_present()
        present = t[dxl.ADDR_PRESENT_POSITION : dxl.ADDR_PRESENT_POSITION + 4]
        t[dxl.ADDR_GOAL_POSITION : dxl.ADDR_GOAL_POSITION + 4] = present  # stop where it is
        self._stop_in_sim()

  def _stop_in_sim(self) -> None:
    m = self.sim.read()
    self.sim.write(m.joint_pos)

  def _take(self, kind: str) -> bool:
    if self.faults.get(kind, 0) > 0:
      self.faults[kind] -= 1
      return True
    return False

  def _refresh_imu(self) -> None:
    m = self.sim.read()
    if not self._take("stale_imu"):
      self._imu_ms = int((time.perf_counter() - self._t0) * 1e3)
    values = np.concatenate([m.imu_quat, m.imu_gyro, m.imu_acc]).astype("<f4").tobytes()
    self.tables[IMU_ID][IMU_ADDR : IMU_ADDR + IMU_BYTES] = values + self._imu_ms.to_bytes(4, "little")

  # ---------------------------------------------------------------- bus
  def _refresh_present(self) -> None:
    m = self.sim.read()
    scale = self.config.scale()
    ticks = self.config.to_ticks(m.joint_pos)
    units = np.round(np.asarray(self.config.directions) * m.joint_vel / scale / VELOCITY_UNIT_RAD_S).astype(np.int64)
    for dxl_id, k in self._index.items():
      t = self.tables[dxl_id]
      t[dxl.ADDR_PRESENT_VELOCITY : dxl.ADDR_PRESENT_VELOCITY + 4] = int(units[k]).to_bytes(4, "little", signed=True)
      t[dxl.ADDR_PRESENT_POSITION : dxl.ADDR_PRESENT_POSITION + 4] = int(ticks[k]).to_bytes(4, "little", signed=True)

  def _reply(self, dxl_id: int, params: bytes = b"") -> None:
    if self._take("drop"):
      return
    if dxl_id != IMU_ID and self._take("hardware_error"):
      self.latched.add(dxl_id)
      self.tables[dxl_id][dxl.ADDR_HARDWARE_ERROR] = 0x20  # overload
      self.tables[dxl_id][dxl.ADDR_TORQUE_ENABLE] = 0  # the servo's shutdown: torque off, latched
      self.sim.torque_off([self._index[dxl_id]])
    error = dxl.ERR_ALERT if dxl_id in self.latched else 0
    packet = bytearray(dxl.status(dxl_id, error, params))
    if self._take("crc"):
      packet[-1] ^= 0xFF
    if self._take("latency"):
      time.sleep(0.02)
    os.write(self._master, bytes(packet))

  def _apply_goals(self) -> None:
    ticks = [
      int.from_bytes(self.tables[i][dxl.ADDR_GOAL_POSITION : dxl.ADDR_GOAL_POSITION + 4], "little", signed=True)
      for i in self.config.ids
    ]
    limp = [self._index[i] for i in self.config.ids if self.tables[i][dxl.ADDR_TORQUE_ENABLE] == 0]
    if limp:
      self.sim.torque_off(limp)
    self.sim.write(self.config.from_ticks(ticks))
    self.sim.advance()

  def _goal_locked(self, dxl_id: int) -> bool:
    return self.tables[dxl_id][dxl.ADDR_BUS_WATCHDOG] == dxl.WATCHDOG_FIRED

  def _handle(self, pkt: dict) -> None:
    if not pkt["crc_ok"]:
      return  # a real servo ignores a corrupted instruction
    if time.perf_counter() < self._silent_until or self._take("lose_instruction"):
      return  # disconnected, or the packet never arrived
    if self._take("disconnect"):
      self._silent_until = time.perf_counter() + 0.01 * (1 + self.faults.pop("disconnect", 0))
      return
    self._heard = time.perf_counter()
    inst, p, dxl_id = pkt["inst"], pkt["params"], pkt["id"]
    ours = dxl_id in self.tables
    if inst == dxl.PING and ours:
      self._reply(dxl_id, self.tables[dxl_id][0:2] + bytes([0x26]))
    elif inst == dxl.WRITE and ours:
      addr = p[0] | (p[1] << 8)
      if addr == dxl.ADDR_TORQUE_ENABLE and p[2] and dxl_id in self.latched:
        pass  # a latched hardware error keeps the torque off until a reboot
      elif not (addr == dxl.ADDR_GOAL_POSITION and self._goal_locked(dxl_id)):
        self.tables[dxl_id][addr : addr + len(p) - 2] = p[2:]
      self._reply(dxl_id)
    elif inst == dxl.REBOOT and ours:
      self.latched.discard(dxl_id)
      self.tables[dxl_id][dxl.ADDR_HARDWARE_ERROR] = 0
      self.tables[dxl_id][dxl.ADDR_TORQUE_ENABLE] = 0
      self._reply(dxl_id)
    elif inst == dxl.READ and ours:
      addr, size = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
      self._refresh_present() if dxl_id != IMU_ID else self._refresh_imu()
      self._reply(dxl_id, bytes(self.tables[dxl_id][addr : addr + size]))
    elif inst == dxl.SYNC_READ:
      addr, size = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
      self._refresh_present()
      for i in p[4:]:
        if i in self.tables:
          time.sleep(self._latency_s / max(len(p) - 4, 1))
          self._reply(i, bytes(self.tables[i][addr : addr + size]))
    elif inst == dxl.SYNC_WRITE:
      addr, size = p[0] | (p[1] << 8), p[2] | (p[3] << 8)
      body = p[4:]
      for k in range(0, len(body), size + 1):
        i = body[k]
        if i in self.tables and not (addr == dxl.ADDR_GOAL_POSITION and self._goal_locked(i)):
          self.tables[i][addr : addr + size] = body[k + 1 : k + 1 + size]
      if addr == dxl.ADDR_GOAL_POSITION:
        self._apply_goals()

  def serve(self, commands) -> None:
    """Answer the bus until told to stop; `commands` is a Pipe for faults and ground truth."""
    buffer = bytearray()
    while True:
      if commands.poll():
        cmd, *args = commands.recv()
        if cmd == "stop":
          return
        if cmd == "inject":
          self.faults[args[0]] = self.faults.get(args[0], 0) + args[1]
        if cmd == "truth":
          commands.send(self.sim.ground_truth())
        if cmd == "table":
          commands.send(bytes(self.tables[args[0]]))
        if cmd == "health":
          self.set_health(*args)
      ready, _, _ = select.select([self._master], [], [], 0.005)
      if not ready:
        # Silence is judged only with nothing waiting: a busy machine that delays this process
        # must not fire the watchdog on packets that did arrive in time.
        self.check_watchdog()
        continue
      buffer += os.read(self._master, 4096)
      while True:
        pkt, used = dxl.parse(buffer)
        del buffer[:used]
        if pkt is None:
          break
        self._handle(pkt)


def _emulator_main(config, initial_joints, latency_s, commands):
  from tars3d_mjx.runtime.sim import SimBackend

  master, slave = os.openpty()
  tty.setraw(slave)
  bus = _Bus(SimBackend(initial_joints=initial_joints), config, master, latency_s)
  commands.send(("ready", os.ttyname(slave)))
  bus.serve(commands)


class ServoBusEmulator:
  """Starts the bus process; `port_name` is the pty to open with the dynamixel backend."""

  def __init__(self, config: RobotConfig | None = None, initial_joints=None, latency_s: float = 0.001):
    import multiprocessing as mp

    self.config = config or RobotConfig()
    # spawn, not fork: the parent may run jax, whose threads do not survive a fork. The child
    # owns the pty and reports the name of its device end.
    ctx = mp.get_context("spawn")
    self._commands, child = ctx.Pipe()
    joints = None if initial_joints is None else np.asarray(initial_joints, float)
    self._process = ctx.Process(target=_emulator_main, daemon=True, args=(self.config, joints, latency_s, child))
    self._process.start()
    if not self._commands.poll(120):
      raise RuntimeError("the servo bus emulator did not start")
    _, self.port_name = self._commands.recv()

  def inject(self, kind: str, count: int = 1) -> None:
    if kind not in FAULTS:
      raise ValueError(f"unknown fault {kind!r}; valid: {', '.join(FAULTS)}")
    self._commands.send(("inject", kind, count))

  def ground_truth(self) -> dict:
    self._commands.send(("truth",))
    return self._commands.recv()

  def table(self, dxl_id: int) -> bytes:
    """A servo's control table as the emulated servo holds it now."""
    self._commands.send(("table", dxl_id))
    return self._commands.recv()

  def set_health(self, voltage_v: float, temperature_c: int) -> None:
    """The input voltage and temperature every emulated servo reports from now on."""
    self._commands.send(("health", voltage_v, temperature_c))

  def close(self) -> None:
    if self._process.is_alive():
      self._commands.send(("stop",))
      self._process.join(timeout=2)
      if self._process.is_alive():
        self._process.kill()
