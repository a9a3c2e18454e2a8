"""The robot runtime's failure paths: policy files the robot's limits refuse, a total safety
layer, and a control loop that commands the safe state however it ends (fault matrix, runtime)."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from tars3d_mjx import constants as c
from tars3d_mjx.runtime import Policy, PolicyFileError, loop
from tars3d_mjx.runtime.safety import safe_targets
from tars3d_mjx.runtime.sim import Measurement
from tars3d_mjx.spec import robot_limits

REPO = pathlib.Path(__file__).resolve().parents[1]
SHIPPED = REPO / "policies" / "roll_cpu.npz"
LIMITS = robot_limits()


def _variant(tmp_path, name, **changes):
  data = dict(np.load(SHIPPED))
  data.update({k: np.asarray(v) for k, v in changes.items()})
  path = tmp_path / f"{name}.npz"
  np.savez(path, **data)
  return path


@pytest.mark.parametrize(
  "name, changes, message",
  [
    ("wide", {"ctrl_high": LIMITS.high + np.array([0.4] + [0] * 6)}, r"ctrl_high\[hip_outer_left\] = 3.0\d* is above"),
    ("low", {"ctrl_low": LIMITS.low - 0.01}, r"ctrl_low\[hip_outer_left\] .* below the joint range"),
    ("fast", {"max_step": np.full(7, 100.0)}, r"max_step\[hip_outer_left\] = 100 is above one period"),
    ("nan", {"ctrl_low": np.full(7, np.nan)}, r"ctrl_low \[nan, .*\] is not finite"),
    ("rate", {"control_dt_s": 0.02}, r"control_dt_s = 0.02: the robot runs at 100 Hz"),
    ("shape", {"max_step": np.full(6, 0.01)}, r"max_step has shape \(6,\); the robot has 7"),
    ("locked", {"locked_mask": np.ones(7, bool), "locked_value": np.full(7, 9.0)}, r"locked_value\[hip_outer_left\]"),
    ("layers0", {"layer_count": 0}, r"layer_count = 0, but the file holds 4 layers"),
    ("layers9", {"layer_count": 9}, r"layer_count = 9, but the file holds 4 layers"),
    ("weights", {"layer_0_kernel": np.full((35, 200), np.nan, np.float32)}, r"layer_0 holds non-finite weights"),
    ("width", {"layer_1_kernel": np.zeros((3, 100), np.float32)}, r"layer_1 has kernel \(3, 100\)"),
    ("std", {"obs_std": np.zeros(35, np.float32)}, r"positive std"),
  ],
)
def test_policy_files_the_robot_refuses(tmp_path, name, changes, message):
  with pytest.raises(PolicyFileError, match=message):
    Policy.load(_variant(tmp_path, name, **changes))


def test_truncated_and_missing_policy_files_are_one_line_errors(tmp_path, capsys):
  from tars3d_mjx import cli

  Policy.load(SHIPPED)  # the shipped file itself passes every check
  truncated = tmp_path / "truncated.npz"
  truncated.write_bytes(SHIPPED.read_bytes()[: SHIPPED.stat().st_size // 2])
  with pytest.raises(PolicyFileError, match="truncated.npz: not a readable .npz"):
    Policy.load(truncated)
  for path in (truncated, tmp_path / "absent.npz"):
    with pytest.raises(SystemExit, match=r"^tars3d run: .*npz: ") as e:
      cli.main(["run", "--policy", str(path), "--backend", "sim", "--duration", "0.1"])
    assert "\n" not in str(e.value)


anything = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=300, deadline=None)
@given(desired=st.lists(anything, min_size=7, max_size=7), last=st.lists(anything, min_size=7, max_size=7))
def test_safety_is_total_even_from_a_non_finite_last_target(desired, last):
  out, held = safe_targets(np.array(desired), np.array(last), LIMITS.low, LIMITS.high, LIMITS.max_step)
  assert np.all(np.isfinite(out)) and np.all(out >= LIMITS.low) and np.all(out <= LIMITS.high)
  if not np.all(np.isfinite(last)):
    assert held


def test_safety_refuses_limits_it_cannot_keep():
  for low, high, step in (
    (np.full(7, np.nan), LIMITS.high, LIMITS.max_step),
    (LIMITS.high, LIMITS.low, LIMITS.max_step),
    (LIMITS.low, LIMITS.high, np.zeros(7)),
  ):
    with pytest.raises(ValueError, match="safety limits"):
      safe_targets(np.zeros(7), np.zeros(7), low, high, step)


class FakeBackend:
  """Records every command; `fail_from` makes reads report a bus fault from that read on."""

  def __init__(self, fail_from=None):
    self.commands, self.reads, self.fail_from = [], 0, fail_from
    self.t = 0.0

  def read(self):
    self.reads += 1
    ok = self.fail_from is None or self.reads < self.fail_from
    return Measurement(
      t_s=self.t,
      joint_pos=np.zeros(7),
      joint_vel=np.zeros(7),
      imu_quat=np.array([1.0, 0, 0, 0]),
      imu_gyro=np.zeros(3),
      imu_acc=np.array([0, 0, c.GRAVITY_M_S2]),
      ok=ok,
      fault="" if ok else "no status packet",
    )

  def write(self, targets):
    self.commands.append(("write", np.asarray(targets).copy()))

  def torque_off(self):
    self.commands.append(("torque_off", None))

  def advance(self):
    self.t += c.CONTROL_DT_S


def test_an_exception_in_the_loop_commands_the_safe_state_and_keeps_the_log(tmp_path):
  spec = Policy.load(SHIPPED).spec
  calls = []

  def policy(obs):
    calls.append(1)
    if len(calls) == 20:
      raise RuntimeError("policy crashed")
    return np.zeros(7)

  backend, log = FakeBackend(), tmp_path / "run.jsonl"
  with pytest.raises(RuntimeError, match="policy crashed"):
    loop.run(policy, backend, spec, 1.0, safe_state="torque_off", log_path=log)
  assert backend.commands[-1][0] == "torque_off"
  lines = [json.loads(line) for line in log.read_text().splitlines()]
  assert len([r for r in lines if "targets" in r]) == 19
  assert lines[-1]["ended"] == {"reason": "RuntimeError: policy crashed", "safe_state": "torque_off"}


def test_a_lasting_fault_escalates_from_hold_to_torque_off():
  spec = Policy.load(SHIPPED).spec
  backend = FakeBackend(fail_from=11)
  summary = loop.run(lambda obs: np.zeros(7), backend, spec, 2.0, safe_state="hold", escalate_after_s=0.2)
  held = [f for f in summary["faults"] if f["action"] == "hold"]
  assert len(held) == 20 and summary["faults"][-1]["action"] == "torque_off"
  assert summary["ended"]["reason"].startswith("fault: no status packet for 0.2 s")
  assert backend.commands[-1][0] == "torque_off" and backend.reads < 40
  # Holding writes the last safe targets, never a new one.
  writes = [t for kind, t in backend.commands[10:-1] if kind == "write"]
  assert writes and all(np.array_equal(w, writes[0]) for w in writes)


@pytest.mark.parametrize(
  "sig, background",
  [(signal.SIGINT, False), (signal.SIGTERM, False), (signal.SIGINT, True)],
  ids=["SIGINT", "SIGTERM", "SIGINT-to-a-background-job"],
)
def test_a_signal_stops_tars3d_run_in_the_safe_state_with_the_log_on_disk(tmp_path, sig, background):
  """SIGINT, SIGTERM, and SIGINT to a process started with SIGINT ignored (what a non-interactive
  shell's background job inherits) each stop `tars3d run` in the safe state."""
  log = tmp_path / "run.jsonl"
  cmd = [sys.executable, "-m", "tars3d_mjx.cli", "run", "--policy", str(SHIPPED), "--backend", "sim"]
  cmd += ["--duration", "60", "--realtime", "--safe-state", "torque_off", "--log", str(log)]
  env = dict(os.environ, PYTHONPATH=str(REPO))
  if background:  # the shell ignores SIGINT, and exec keeps an ignored signal ignored
    cmd = ["sh", "-c", 'trap "" INT; exec "$0" "$@"', *cmd]
  proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
  deadline = time.time() + 120
  while not (log.is_file() and log.stat().st_size > 0):
    assert proc.poll() is None and time.time() < deadline, "tars3d run ended before it logged"
    time.sleep(0.1)
  time.sleep(0.3)
  proc.send_signal(sig)
  _, err = proc.communicate(timeout=30)
  assert proc.returncode != 0
  assert "safe state" in err.splitlines()[-1]
  last = json.loads(log.read_text().splitlines()[-1])
  assert last["ended"]["safe_state"] == "torque_off"
  assert last["ended"]["reason"].startswith("KeyboardInterrupt" if sig == signal.SIGINT else "SystemExit")


def test_the_true_state_source_feeds_the_sim_backend_s_axle_velocity_and_height():
  from tars3d_mjx import observation as obs_lib
  from tars3d_mjx.runtime.sim import SimBackend

  spec = Policy.load(SHIPPED).spec
  seen = {}
  for state in loop.STATE_SOURCES:
    backend = SimBackend(initial_joints=np.where(spec.locked_mask, spec.locked_value, 0.0))
    rows = []

    def policy(obs, backend=backend, rows=rows):
      truth = backend.ground_truth()  # the state this observation was built from
      rows.append((obs, truth))
      return np.full(7, 0.5)  # moves the legs: the estimate and the truth part

    loop.run(policy, backend, spec, 0.5, state=state)
    seen[state] = rows
  for state, rows in seen.items():
    speed = np.array([np.linalg.norm(o[obs_lib.OBS_SLICES["lin_vel"]]) for o, _ in rows])
    true_speed = np.array([np.linalg.norm(t["lin_vel"]) for _, t in rows])
    height = np.array([o[obs_lib.OBS_SLICES["base_height"]][0] for o, _ in rows])
    true_height = np.array([t["centre"][2] for _, t in rows])
    matches = np.allclose(speed, true_speed, atol=1e-5) and np.allclose(height, true_height, atol=1e-5)
    assert matches == (state == "truth"), state
  with pytest.raises(ValueError, match="state source 'oracle'; valid: estimator, truth"):
    loop.run(lambda obs: np.zeros(7), FakeBackend(), spec, 0.1, state="oracle")
  with pytest.raises(ValueError, match="FakeBackend does not"):
    loop.run(lambda obs: np.zeros(7), FakeBackend(), spec, 0.1, state="truth")
