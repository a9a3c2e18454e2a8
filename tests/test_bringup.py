"""Robot bring-up against the emulated bus: `robot check`, a calibration round trip, the BNO055
driver against its emulated device, and the IMU's mounting."""

import dataclasses
import json

from conftest import EMULATOR_LATENCY_TIMER_MS
import mujoco
import numpy as np
import pytest

from tars3d_mjx import constants as c
from tars3d_mjx.runtime import bno055, bringup
from tars3d_mjx.runtime.dynamixel import DynamixelBackend, RobotConfig
from tars3d_mjx.runtime.emulator import ServoBusEmulator

# The servo bus in real time against its emulator process: no other test runs beside these.
pytestmark = pytest.mark.realtime

ZERO = np.zeros(len(c.ACTUATED_JOINTS))
# The robot as built: each horn a few ticks off, two servos mounted the other way round.
BUILT = RobotConfig(
  offsets=(120, -75, 40, 0, 300, -220, 15),
  directions=(1, -1, 1, 1, -1, 1, -1),
  latency_timer_ms=EMULATOR_LATENCY_TIMER_MS,
)


@pytest.fixture(scope="module")
def built_robot():
  emulator = ServoBusEmulator(config=BUILT, initial_joints=ZERO)
  yield emulator
  emulator.close()


def test_check_reports_every_servo_and_the_imu(built_robot):
  report = bringup.check(built_robot.port_name, BUILT)
  assert report["ok"], report["problems"]
  assert [r["id"] for r in report["servos"]] == list(BUILT.ids)
  for row in report["servos"]:
    assert row["model"] == 1060 and row["firmware"] == 46 and row["voltage_v"] == pytest.approx(12.0)
    assert row["position"] == pytest.approx(0.0, abs=2e-3) and row["inside_range"]
  assert np.linalg.norm(report["imu"]["acc"]) == pytest.approx(c.GRAVITY_M_S2, rel=0.2)
  assert "all servos and the IMU check out" in bringup.format_check(report)


def test_check_names_what_is_wrong(built_robot):
  # Read with the offsets of an uncalibrated config, the hips' poses are off by the horns' offsets.
  report = bringup.check(built_robot.port_name, dataclasses.replace(BUILT, ids=(1, 2, 3, 4, 5, 6, 9)))
  assert not report["ok"]
  assert any("slide_4 (ID 9): no reply to ping" in p for p in report["problems"])
  built_robot.set_health(9.0, 75)
  try:
    report = bringup.check(built_robot.port_name, BUILT)
  finally:
    built_robot.set_health(12.0, 35)
  text = "\n".join(report["problems"])
  assert "9.0 V outside [9.6, 12.6] V" in text and "75 deg C above 70" in text


def test_calibration_round_trip(built_robot, tmp_path):
  start = dataclasses.replace(BUILT, offsets=(0,) * 7)  # directions known, offsets not
  before = bringup.check(built_robot.port_name, start)
  read = np.array([r["position"] for r in before["servos"]])
  assert np.all(np.abs(read[[0, 1, 2, 4, 5, 6]]) > 1e-4)  # the horns' offsets, read as joint angles
  calibrated = bringup.calibrate(built_robot.port_name, start, ZERO)
  assert calibrated.offsets == BUILT.offsets
  path = tmp_path / "robot.json"
  bringup.save_config(calibrated, path)
  loaded = RobotConfig.load(path)
  assert loaded == calibrated and json.loads(path.read_text())["offsets"] == list(BUILT.offsets)
  after = bringup.check(built_robot.port_name, loaded)
  assert after["ok"], after["problems"]
  np.testing.assert_allclose([r["position"] for r in after["servos"]], ZERO, atol=2e-3)
  with pytest.raises(ValueError, match="needs 7"):
    bringup.calibrate(built_robot.port_name, start, np.zeros(3))


def test_the_example_robot_config_loads_and_explains_every_key():
  from pathlib import Path

  path = Path(__file__).resolve().parents[1] / "examples" / "robot.json"
  data = json.loads(path.read_text())
  config = RobotConfig.load(path)
  for key in dataclasses.asdict(config):
    assert key in data, key
  explained = {k[1:] for k in data if k.startswith("_")}
  missing = [
    k for k in dataclasses.asdict(config) if k not in explained and not any(k.startswith(e) for e in explained)
  ]
  assert not missing, missing


def _still_source():
  return np.array([0.92387953, 0.0, 0.38268343, 0.0]), np.array([0.1, -0.25, 3.0]), np.array([0.3, -0.2, 9.81])


def test_the_bno055_driver_reads_its_emulated_device():
  emulator = bno055.Bno055Emulator(_still_source)
  try:
    imu = bno055.Bno055Imu(emulator.port_name)
    assert emulator.registers[bno055.REG_OPR_MODE] == bno055.MODE_NDOF
    assert emulator.registers[bno055.REG_UNIT_SEL] == bno055.UNITS_RAD_S_M_S2
    quat, gyro, acc, stamp = imu.read()
    want = _still_source()
    np.testing.assert_allclose(quat, want[0], atol=1 / 16384)
    np.testing.assert_allclose(gyro, want[1], atol=1 / 900)
    np.testing.assert_allclose(acc, want[2], atol=1 / 100)
    emulator.drop_next(1)  # one lost request: the driver asks again
    np.testing.assert_allclose(imu.read()[1], want[1], atol=1 / 900)
    emulator.drop_next(10)
    with pytest.raises(ConnectionError, match="BNO055 on .*no reply"):
      imu.read()
    imu.close()
  finally:
    emulator.close()


def test_the_bno055_is_refused_when_the_chip_is_not_one():
  emulator = bno055.Bno055Emulator(_still_source)
  emulator.registers[bno055.REG_CHIP_ID] = 0x55
  try:
    with pytest.raises(ConnectionError, match="chip id 0x55, expected 0xa0"):
      bno055.Bno055Imu(emulator.port_name)
  finally:
    emulator.close()
  with pytest.raises(ConnectionError, match="cannot open /dev/no-such-imu"):
    bno055.Bno055Imu("/dev/no-such-imu")


def test_a_robot_with_a_bno055_and_a_turned_mounting(built_robot):
  emulator = bno055.Bno055Emulator(_still_source)
  # The BNO055 mounted turned 90 deg about L1's z: L1 x = IMU y, L1 y = -IMU x.
  config = dataclasses.replace(
    BUILT, imu="bno055", imu_port=emulator.port_name, imu_axes=(1, 0, 2), imu_signs=(1, -1, 1)
  )
  backend = DynamixelBackend(built_robot.port_name, config)
  try:
    m = backend.read()
    quat, gyro, acc = _still_source()
    np.testing.assert_allclose(m.imu_gyro, [gyro[1], -gyro[0], gyro[2]], atol=2 / 900)
    np.testing.assert_allclose(m.imu_acc, [acc[1], -acc[0], acc[2]], atol=2 / 100)
    # The body's orientation: the IMU's, turned back by the mounting.
    rot_imu, rot_body = np.zeros(9), np.zeros(9)
    mujoco.mju_quat2Mat(rot_imu, quat)
    mujoco.mju_quat2Mat(rot_body, m.imu_quat)
    mount = config.imu_rotation()
    np.testing.assert_allclose(rot_body.reshape(3, 3), rot_imu.reshape(3, 3) @ mount.T, atol=1e-3)
  finally:
    backend.close()
    emulator.close()


def test_imu_settings_are_checked():
  with pytest.raises(ValueError, match="determinant -1"):
    RobotConfig(imu_axes=(0, 1, 2), imu_signs=(1, 1, -1))
  with pytest.raises(ValueError, match="needs imu_port"):
    RobotConfig(imu="bno055")
  with pytest.raises(ValueError, match="imu = 'mpu6050'; valid: bus, bno055"):
    RobotConfig(imu="mpu6050")
  with pytest.raises(ValueError, match="imu_id"):
    RobotConfig(imu_id=3)


def test_the_robot_commands(built_robot, tmp_path, capsys):
  from tars3d_mjx import cli

  start = tmp_path / "start.json"
  bringup.save_config(dataclasses.replace(BUILT, offsets=(0,) * 7), start)
  out = tmp_path / "robot.json"
  assert (
    cli.main(["robot", "calibrate", "--port", built_robot.port_name, "--robot-config", str(start), "-o", str(out)]) == 0
  )
  assert RobotConfig.load(out).offsets == BUILT.offsets
  assert cli.main(["robot", "check", "--port", built_robot.port_name, "--robot-config", str(out)]) == 0
  assert "all servos and the IMU check out" in capsys.readouterr().out
  with pytest.raises(SystemExit, match="--pose 'sideways'; valid: zero, stand, roll"):
    cli.main(["robot", "calibrate", "--port", built_robot.port_name, "--pose", "sideways"])
  with pytest.raises(SystemExit, match="tars3d robot check: cannot open /dev/no-such-port"):
    cli.main(["robot", "check", "--port", "/dev/no-such-port"])
