"""Robot bring-up: `tars3d robot check` and `tars3d robot calibrate`, torque off throughout.

`check` pings every servo of a robot config and reads what it reports (model number, firmware,
input voltage, temperature, hardware error status, pose), judging each against the config's
limits and the robot's joint ranges, then reads the IMU once. `calibrate` reads the servos in a
known pose (by default the robot's zero pose: every joint at 0) and records each servo's zero
offset so that the config reads that pose there; it writes the config atomically.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from tars3d_mjx import constants as c
from tars3d_mjx.runtime import dxl_protocol as dxl
from tars3d_mjx.runtime.dynamixel import CENTER_TICK, TICKS_PER_REV, RobotConfig, _signed32

ADDR_FIRMWARE_VERSION = 6  # 1 byte


class _Bus:
  """A Protocol 2.0 port opened without touching the servos' torque."""

  # A missed status packet costs one SDK timeout (~20 ms at the default latency timer); five
  # tries ride out a busy host without mistaking it for a missing servo.
  def __init__(self, port_name: str, config: RobotConfig, tries: int = 5):
    import dynamixel_sdk as sdk
    from dynamixel_sdk import port_handler

    port_handler.LATENCY_TIMER = config.latency_timer_ms
    self.sdk, self.tries, self.name = sdk, tries, port_name
    self.port = sdk.PortHandler(port_name)
    self.packet = sdk.PacketHandler(2.0)
    try:
      opened = self.port.openPort() and self.port.setBaudRate(config.baudrate)
    except Exception as e:  # pyserial raises SerialException for a missing or busy device
      raise ConnectionError(f"cannot open {port_name} at {config.baudrate} baud: {e}") from e
    if not opened:
      raise ConnectionError(f"cannot open {port_name} at {config.baudrate} baud")

  def ping(self, dxl_id: int):
    for _ in range(self.tries):
      model, result, _ = self.packet.ping(self.port, dxl_id)
      if result == self.sdk.COMM_SUCCESS:
        return model
      self.port.clearPort()  # drop a late reply before the next try
    return None

  def read(self, dxl_id: int, addr: int, size: int):
    """(value or None, status error byte)."""
    read = {1: self.packet.read1ByteTxRx, 2: self.packet.read2ByteTxRx, 4: self.packet.read4ByteTxRx}[size]
    for _ in range(self.tries):
      try:
        value, result, error = read(self.port, dxl_id, addr)
      except IndexError:  # the SDK parsed a late reply to an earlier, timed-out request: too short
        result = None
      if result == self.sdk.COMM_SUCCESS:
        return value, error
      self.port.clearPort()  # drop a late reply before the next try
    return None, 0

  def close(self) -> None:
    self.port.closePort()


def check(port_name: str, config: RobotConfig, imu=None) -> dict:
  """Every servo's reply and health against `config`, and one IMU reading: {"servos": [...],
  "imu": {...}, "problems": [one line each], "ok": bool}. Torque is never switched on."""
  from tars3d_mjx.runtime.dynamixel import BusImu
  from tars3d_mjx.spec import robot_limits

  limits = robot_limits()
  bus = _Bus(port_name, config)
  servos, problems = [], []
  try:
    for k, (dxl_id, joint) in enumerate(zip(config.ids, c.ACTUATED_JOINTS)):
      row = {"joint": joint, "id": dxl_id}
      model = bus.ping(dxl_id)
      row["model"] = model
      if model is None:
        problems.append(f"{joint} (ID {dxl_id}): no reply to ping on {port_name}")
        servos.append(row)
        continue
      if model != dxl.MODEL_NUMBER_XL430:
        problems.append(f"{joint} (ID {dxl_id}): model {model}, expected an XL430 ({dxl.MODEL_NUMBER_XL430})")
      firmware, _ = bus.read(dxl_id, ADDR_FIRMWARE_VERSION, 1)
      volts, _ = bus.read(dxl_id, dxl.ADDR_PRESENT_INPUT_VOLTAGE, 2)
      temperature, _ = bus.read(dxl_id, dxl.ADDR_PRESENT_TEMPERATURE, 1)
      hw_error, _ = bus.read(dxl_id, dxl.ADDR_HARDWARE_ERROR, 1)
      ticks, _ = bus.read(dxl_id, dxl.ADDR_PRESENT_POSITION, 4)
      row.update(firmware=firmware, hardware_error=hw_error, temperature_c=temperature)
      row["voltage_v"] = None if volts is None else volts / 10
      if None in (firmware, volts, temperature, hw_error, ticks):
        problems.append(f"{joint} (ID {dxl_id}): a register read failed")
        servos.append(row)
        continue
      if not config.min_voltage_v <= row["voltage_v"] <= config.max_voltage_v:
        problems.append(
          f"{joint} (ID {dxl_id}): input {row['voltage_v']:.1f} V outside "
          f"[{config.min_voltage_v}, {config.max_voltage_v}] V"
        )
      if temperature > config.max_temperature_c:
        problems.append(f"{joint} (ID {dxl_id}): {temperature} deg C above {config.max_temperature_c}")
      if hw_error:
        problems.append(f"{joint} (ID {dxl_id}): hardware error status {hw_error:#04x} (reboot the servo)")
      position = float(config.from_ticks(np.full(len(config.ids), _signed32(ticks)))[k])
      row["position"] = position
      margin = config.preflight_margin * (limits.high[k] - limits.low[k])
      row["inside_range"] = bool(limits.low[k] - margin <= position <= limits.high[k] + margin)
      if not row["inside_range"]:
        problems.append(
          f"{joint} (ID {dxl_id}): at {position:.3f}, outside its range [{limits.low[k]:.3f}, {limits.high[k]:.3f}] "
          "(wrong offset or direction? run tars3d robot calibrate)"
        )
      servos.append(row)
    imu_row = {}
    try:
      reader = imu or BusImu(config.imu_id, config.imu_address)
      if hasattr(reader, "backend"):
        reader.backend = bus
        bus.describe = lambda result: bus.packet.getTxRxResult(result)
      quat, gyro, acc, _ = reader.read()
      imu_row = {"quat": list(map(float, quat)), "gyro": list(map(float, gyro)), "acc": list(map(float, acc))}
      g = float(np.linalg.norm(acc))
      if not 0.8 * c.GRAVITY_M_S2 <= g <= 1.2 * c.GRAVITY_M_S2:
        problems.append(f"IMU: |acc| = {g:.2f} m/s^2 at rest, expected about {c.GRAVITY_M_S2:.2f}")
      if abs(float(np.linalg.norm(quat)) - 1) > 0.05:
        problems.append(f"IMU: quaternion norm {float(np.linalg.norm(quat)):.3f}, expected 1")
    except ConnectionError as e:
      problems.append(f"IMU: {e}")
  finally:
    bus.close()
  return {"port": port_name, "servos": servos, "imu": imu_row, "problems": problems, "ok": not problems}


def calibrate(port_name: str, config: RobotConfig, pose=None) -> RobotConfig:
  """The config with each servo's zero offset set so that it reads `pose` (joint units, actuator
  order; default every joint at 0) where it stands now. Directions stay the config's."""
  pose = np.zeros(len(c.ACTUATED_JOINTS)) if pose is None else np.asarray(pose, float)
  if pose.shape != (len(c.ACTUATED_JOINTS),):
    raise ValueError(
      f"calibration pose has {pose.size} values; needs {len(c.ACTUATED_JOINTS)} ({', '.join(c.ACTUATED_JOINTS)})"
    )
  bus = _Bus(port_name, config)
  try:
    ticks = []
    for dxl_id, joint in zip(config.ids, c.ACTUATED_JOINTS):
      raw, _ = bus.read(dxl_id, dxl.ADDR_PRESENT_POSITION, 4)
      if raw is None:
        raise ConnectionError(f"{joint} (ID {dxl_id}): present position unread on {port_name}")
      ticks.append(_signed32(raw))
  finally:
    bus.close()
  # ticks = dir * angle * 4096 / 2 pi + 2048 + offset, with angle = pose / scale
  angle_ticks = np.asarray(config.directions) * pose / config.scale() * TICKS_PER_REV / (2 * math.pi)
  offsets = np.round(np.asarray(ticks) - CENTER_TICK - angle_ticks).astype(int)
  bad = [(j, int(o)) for j, o in zip(c.ACTUATED_JOINTS, offsets) if abs(o) >= TICKS_PER_REV // 2]
  if bad:
    raise ValueError(
      f"offsets {bad} are half a turn or more: a servo horn is mounted a half turn off, or the pose is not the "
      "one given; remount it or give --pose"
    )
  return dataclasses.replace(config, offsets=tuple(int(o) for o in offsets))


def save_config(config: RobotConfig, path) -> None:
  """Write a robot config as JSON, atomically."""
  from tars3d_mjx.io import atomic_write_text

  data = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(config).items()}
  atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def format_check(report: dict) -> str:
  lines = [f"{'joint':<16} {'ID':>3} {'model':>5} {'fw':>3} {'V':>5} {'degC':>4} {'hw err':>6} {'position':>9}  range"]
  for r in report["servos"]:
    fmt = lambda key, spec, r=r: "-" if r.get(key) is None else format(r[key], spec)
    inside = {True: "ok", False: "OUTSIDE", None: "-"}[r.get("inside_range")]
    lines.append(
      f"{r['joint']:<16} {r['id']:>3} {fmt('model', 'd'):>5} {fmt('firmware', 'd'):>3} {fmt('voltage_v', '.1f'):>5} "
      f"{fmt('temperature_c', 'd'):>4} {fmt('hardware_error', '#04x'):>6} {fmt('position', '+.3f'):>9}  {inside}"
    )
  if report["imu"]:
    lines.append(
      f"IMU: quat {np.round(report['imu']['quat'], 3).tolist()}, |acc| {np.linalg.norm(report['imu']['acc']):.2f} m/s^2"
    )
  lines += [f"problem: {p}" for p in report["problems"]] or ["all servos and the IMU check out"]
  return "\n".join(lines)
