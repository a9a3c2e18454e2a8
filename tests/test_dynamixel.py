"""The `dynamixel` backend end to end through the real dynamixel-sdk against the bus emulator."""

import dataclasses
import pathlib
import time

from conftest import EMULATOR_LATENCY_TIMER_MS, compiled
import numpy as np
import pytest

from tars3d_mjx import constants as c
from tars3d_mjx import controllers
from tars3d_mjx.runtime import dxl_protocol as dxl
from tars3d_mjx.runtime import loop
from tars3d_mjx.runtime.dynamixel import DynamixelBackend, RobotConfig
from tars3d_mjx.runtime.emulator import ServoBusEmulator

# The servo bus in real time against its emulator process: no other test runs beside these.
pytestmark = pytest.mark.realtime

EMULATOR = RobotConfig(latency_timer_ms=EMULATOR_LATENCY_TIMER_MS)


def test_protocol_framing():
  # Robotis' e-manual ping example: FF FF FD 00 01 03 00 01 19 4E.
  assert dxl.build(1, dxl.PING) == bytes.fromhex("FFFFFD0001030001194E")
  payload = bytes([0x01, 0xFF, 0xFF, 0xFD, 0x02])
  assert dxl.stuff(payload) == bytes([0x01, 0xFF, 0xFF, 0xFD, 0xFD, 0x02])
  assert dxl.unstuff(dxl.stuff(payload)) == payload
  pkt, used = dxl.parse(bytearray(b"\x00junk" + dxl.status(3, 0x80, payload)))
  assert pkt == {"id": 3, "inst": dxl.STATUS, "params": bytes([0x80]) + payload, "crc_ok": True}
  bad = bytearray(dxl.build(1, dxl.PING))
  bad[-1] ^= 1
  assert dxl.parse(bad)[0]["crc_ok"] is False


def test_ticks_round_trip():
  cfg = RobotConfig(offsets=(10, -5, 0, 3, 0, 0, 0), directions=(1, -1, 1, 1, -1, 1, 1))
  q = np.array([1.0, -0.5, 2.5, 0.01, -0.015, 0.0, 0.016])
  back = cfg.from_ticks(cfg.to_ticks(q))
  # Half a tick: 0.044 deg on a hip, 0.044 deg x 13 mm = 0.01 mm on a slide.
  np.testing.assert_allclose(back[:3], q[:3], atol=c.ENCODER_RESOLUTION_RAD / 2 + 1e-9)
  np.testing.assert_allclose(back[3:], q[3:], atol=c.ENCODER_RESOLUTION_RAD / 2 * c.PINION_RADIUS_M + 1e-9)
  assert int(RobotConfig().to_ticks(np.zeros(7))[0]) == 2048


def _emulated_bus():
  """(env, emulator, backend): the roll env's start pose on an emulated bus, closed after use."""
  env = compiled("roll")[0]
  emulator = ServoBusEmulator(initial_joints=np.asarray(env.init_joints))
  backend = DynamixelBackend(emulator.port_name, EMULATOR)
  yield env, emulator, backend
  backend.close()
  emulator.close()


@pytest.fixture(scope="module")
def bus():
  yield from _emulated_bus()


@pytest.fixture
def own_bus():
  """A bus of its own for a test that leaves servos latched, stopped or disconnected."""
  yield from _emulated_bus()


def _inject_at(emulator, kind, count, step=20):
  """A still policy that injects a fault into the bus at its `step`-th call (the loop needs a
  good first reading to start)."""
  calls = []

  def policy(obs):
    calls.append(1)
    if len(calls) == step:
      emulator.inject(kind, count)
    return np.zeros(7)

  return policy


def test_rolls_through_the_sdk_at_100hz(bus):
  env, emulator, backend = bus
  spec = env.task_spec
  start = emulator.ground_truth()["centre"]
  summary = loop.run(lambda o: controllers.wheel_roll_action(np, o), backend, spec, 10.0, realtime=True)
  moved = emulator.ground_truth()["centre"] - start
  print("dynamixel loop:", {k: v for k, v in summary.items() if k != "faults"}, "faults:", len(summary["faults"]))
  assert moved[0] > 1.0  # it rolls (about 0.27 m/s with this pattern)
  # Loose bounds: CI's 2 cores also run pytest. The idle-machine figures (p99 jitter < 2 ms) come
  # from benchmarks/dynamixel_loop.py and are recorded in benchmarks/RESULTS.md.
  assert len(summary["faults"]) < 0.25 * summary["steps"]
  assert summary["jitter_p99_ms"] is not None  # paced; its figure on an idle machine is the benchmark's


@pytest.mark.parametrize(
  "kind,reason",
  [("drop", "no status packet"), ("crc", "CRC"), ("stale_imu", "stale IMU")],
)
def test_injected_faults_reach_the_safe_state(bus, kind, reason):
  env, emulator, backend = bus
  spec = env.task_spec
  emulator.inject(kind, 1 if kind != "stale_imu" else 10)
  summary = loop.run(lambda o: np.random.default_rng(0).uniform(-1, 1, 7), backend, spec, 0.3, realtime=True)
  assert any(reason.lower() in f["fault"].lower() for f in summary["faults"]), summary["faults"]
  # A fault in the read that starts the loop waits for a good reading; later ones hold.
  assert all(f["action"] == ("wait" if f["step"] < 0 else "hold") for f in summary["faults"])
  # The bus recovers once the fault clears (a reply missed on a loaded machine gets another read).
  assert any(backend.read().ok for _ in range(5))
  with pytest.raises(ValueError, match="valid: drop, crc"):
    emulator.inject("meteor")


@pytest.mark.parametrize(
  "field, value, message",
  [
    ("directions", [1, 0, 1, 1, 1, 1, 1], r"directions: \[0\]; each direction is 1 or -1"),
    ("directions", [1, 2, 1, 1, 1, 1, 1], r"directions: \[2\]"),
    ("ids", [1, 1, 3, 4, 5, 6, 7], r"ids = \[1, 1, 3, 4, 5, 6, 7\]: each servo needs its own ID"),
    ("ids", [1, 2, 3, 4, 5, 6, 300], r"ids: \[300\] outside the servo IDs 0-252"),
    ("ids", [1, 2, 3], r"ids = \(1, 2, 3\): needs 7 integers"),
    ("offsets", [0, 0, 0, 0, 0, 0, 100000], r"offsets: \[100000\] ticks"),
    ("offsets", [0.5, 0, 0, 0, 0, 0, 0], r"offsets = .*needs 7 integers"),
    ("baudrate", "1000000", r"baudrate = '1000000'; valid: 9600, 57600"),
    ("baudrate", 12345, r"baudrate = 12345"),
    ("latency_timer_ms", -1, r"latency_timer_ms = -1: a number of ms in \(0, 16\]"),
    ("profile_velocity", -3, r"profile_velocity = -3"),
    ("colour", "red", r"unknown robot config keys \['colour'\]"),
  ],
)
def test_robot_config_refuses_nonsense_field_by_field(tmp_path, field, value, message):
  import json

  path = tmp_path / "robot.json"
  path.write_text(json.dumps({field: value}))
  with pytest.raises(ValueError, match=message):
    RobotConfig.load(path)


def test_robot_config_errors_are_one_line_in_the_cli(tmp_path):
  from tars3d_mjx import cli

  path = tmp_path / "robot.json"
  path.write_text('{"ids": [1, 2')
  with pytest.raises(SystemExit, match=r"^tars3d run: .*robot.json: not valid JSON"):
    policy = pathlib.Path(__file__).resolve().parents[1] / "policies" / "roll_cpu.npz"
    cli.main(["run", "--policy", str(policy), "--backend", "dynamixel", "--robot-config", str(path)])


def test_a_set_up_that_fails_midway_leaves_no_servo_torqued():
  import dynamixel_sdk as sdk

  emulator = ServoBusEmulator()
  try:
    # Servos 1-6 start torqued, as a crashed earlier run leaves them; servo 99 is not on the bus.
    port, packet = sdk.PortHandler(emulator.port_name), sdk.PacketHandler(2.0)
    assert port.openPort()
    try:
      for dxl_id in range(1, 7):
        for _ in range(5):  # a reply the SDK's ~20 ms timeout misses on a loaded machine gets another try
          result, error = packet.write1ByteTxRx(port, dxl_id, dxl.ADDR_TORQUE_ENABLE, 1)
          if result == sdk.COMM_SUCCESS:
            break
        assert emulator.table(dxl_id)[dxl.ADDR_TORQUE_ENABLE] == 1
    finally:
      port.closePort()
    config = dataclasses.replace(EMULATOR, ids=(1, 2, 3, 4, 5, 6, 99))
    with pytest.raises(ConnectionError, match="servo 99 does not answer"):
      DynamixelBackend(emulator.port_name, config)
    # The servos' own control tables, read from the emulator rather than over the bus, where a
    # late status packet of the failed backend's last writes could be taken for the answer.
    torqued = [i for i in range(1, 7) if emulator.table(i)[dxl.ADDR_TORQUE_ENABLE] != 0]
    assert not torqued, f"servos {torqued} left torqued"
    reopened = sdk.PortHandler(emulator.port_name)
    assert reopened.openPort()  # the failed backend closed the port it had opened
    reopened.closePort()
  finally:
    emulator.close()


def test_a_hardware_error_latches_drops_torque_and_escalates(own_bus):
  import dynamixel_sdk as sdk

  env, emulator, backend = own_bus
  summary = loop.run(
    _inject_at(emulator, "hardware_error", 1), backend, env.task_spec, 3.0, realtime=True, escalate_after_s=0.2
  )
  faults = [f for f in summary["faults"] if "hardware error" in f["fault"]]
  assert len(faults) > 5 and faults[-1]["action"] == "torque_off"  # it stays: latched, not cleared
  assert summary["ended"]["safe_state"] == "torque_off"
  hit = next(i for i in backend.config.ids if emulator.table(i)[dxl.ADDR_HARDWARE_ERROR])
  assert emulator.table(hit)[dxl.ADDR_TORQUE_ENABLE] == 0
  assert not backend.read().ok
  # Only a reboot clears it (a reply missed on a loaded machine gets another try).
  assert any(backend.packet.reboot(backend.port, hit)[0] == sdk.COMM_SUCCESS for _ in range(5))
  assert any(backend.read().ok for _ in range(5))


def test_the_watchdog_stops_the_servos_when_the_host_goes_silent(own_bus):
  env, emulator, backend = own_bus
  loop.run(lambda o: np.zeros(7), backend, env.task_spec, 0.2, realtime=True)
  assert emulator.table(1)[98] == backend.config.watchdog_ms // 20  # armed by the loop's first command
  time.sleep(4 * backend.config.watchdog_ms / 1e3)  # the host says nothing
  table = emulator.table(1)
  assert table[98] == dxl.WATCHDOG_FIRED
  assert table[dxl.ADDR_GOAL_POSITION : dxl.ADDR_GOAL_POSITION + 4] == table[132:136]  # stopped where it was
  backend.write(np.full(7, 0.01))  # ignored while the watchdog error stands: the host re-arms first
  assert emulator.table(1)[dxl.ADDR_GOAL_POSITION : dxl.ADDR_GOAL_POSITION + 4] == table[132:136]
  backend.arm_watchdog()
  backend.write(np.full(7, 0.01))
  assert emulator.table(1)[dxl.ADDR_GOAL_POSITION : dxl.ADDR_GOAL_POSITION + 4] != table[132:136]


def test_a_host_stall_that_fires_the_watchdog_is_a_fault_and_the_loop_goes_on(own_bus):
  env, emulator, backend = own_bus
  calls, written = [], []

  def stalls_once(obs):
    calls.append(1)
    if len(calls) == 30:
      time.sleep(2.5 * backend.config.watchdog_ms / 1e3)  # a stalled host: the servos stop
    return controllers.wheel_roll_action(np, obs)

  write = backend.write
  backend.write = lambda targets: (written.append(np.array(targets)), write(targets))
  summary = loop.run(stalls_once, backend, env.task_spec, 1.0, realtime=True)
  fired = [f for f in summary["faults"] if "bus watchdog fired" in f["fault"]]
  assert len(fired) == 1 and "re-armed" in fired[0]["fault"] and fired[0]["action"] == "hold", summary["faults"]
  assert summary["ended"]["reason"] == "duration"  # one period held, then the policy again
  table = emulator.table(1)
  assert table[98] == backend.config.watchdog_ms // 20  # armed again, not fired
  # The servos obey again: servo 1's goal is the loop's last command, not where it stopped.
  goal = int.from_bytes(table[dxl.ADDR_GOAL_POSITION : dxl.ADDR_GOAL_POSITION + 4], "little", signed=True)
  assert goal == int(backend.config.to_ticks(written[-1])[0])


def test_a_disconnect_ends_in_the_safe_state_and_the_watchdog(own_bus):
  env, emulator, backend = own_bus
  disconnect = _inject_at(emulator, "disconnect", 150)  # 1.5 s without a packet in or out
  summary = loop.run(disconnect, backend, env.task_spec, 3.0, realtime=True, escalate_after_s=0.3)
  assert summary["faults"][-1]["action"] == "torque_off" and summary["ended"]["reason"].startswith("fault")
  time.sleep(2.0)  # the torque-off packets were lost with the link: the watchdog stopped the servos
  assert all(emulator.table(i)[98] == dxl.WATCHDOG_FIRED for i in backend.config.ids)


def test_low_voltage_and_heat_are_faults(own_bus):
  env, emulator, backend = own_bus
  emulator.set_health(8.0, 35)
  summary = loop.run(lambda o: np.zeros(7), backend, env.task_spec, 1.0, realtime=True, escalate_after_s=0.2)
  assert any("input 8.0 V outside [9.6, 12.6] V" in f["fault"] for f in summary["faults"])
  emulator.set_health(12.0, 75)
  assert any("at 75 deg C, above 70" in backend.health() for _ in range(3))
  emulator.set_health(12.0, 35)
  assert any(backend.health() == "" for _ in range(3))


def test_the_imu_is_read_before_torque_on_and_a_missed_reply_gets_another_try():
  from tars3d_mjx.runtime.dynamixel import BusImu

  emulator = ServoBusEmulator()
  try:
    # No IMU at ID 201: the set-up fails with the servos never torqued, and says why.
    with pytest.raises(ConnectionError, match=r"set-up: no reading from the IMU in 3 tries: IMU 201"):
      DynamixelBackend(emulator.port_name, dataclasses.replace(EMULATOR, imu_id=201))
    assert all(emulator.table(i)[dxl.ADDR_TORQUE_ENABLE] == 0 for i in RobotConfig().ids)

    class MissesOnce(BusImu):
      calls = 0

      def read(self):
        MissesOnce.calls += 1
        if MissesOnce.calls == 1:
          raise ConnectionError("IMU 200: [TxRxResult] There is no status packet!")
        return super().read()

    backend = DynamixelBackend(emulator.port_name, EMULATOR, imu=MissesOnce())
    try:
      assert MissesOnce.calls == 2 and backend.read().ok
      assert all(emulator.table(i)[dxl.ADDR_TORQUE_ENABLE] == 1 for i in backend.config.ids)
    finally:
      backend.close()
  finally:
    emulator.close()


def test_preflight_refuses_a_pose_outside_the_ranges():
  emulator = ServoBusEmulator()
  try:
    # A slide read 1500 ticks off: far outside its travel.
    wrong = dataclasses.replace(EMULATOR, offsets=(0, 0, 0, 1500, 0, 0, 0))
    with pytest.raises(ConnectionError, match=r"pre-flight: slide_1 \(servo 4\) reads .* outside its range"):
      DynamixelBackend(emulator.port_name, wrong)
    assert all(emulator.table(i)[dxl.ADDR_TORQUE_ENABLE] == 0 for i in wrong.ids)  # never torqued
  finally:
    emulator.close()
