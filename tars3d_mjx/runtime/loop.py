"""The fixed-rate control loop: read -> estimate -> observe -> policy -> safety -> command."""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np

from tars3d_mjx import actions as actions_lib
from tars3d_mjx import constants as c
from tars3d_mjx import modes
from tars3d_mjx import observation as obs_lib
from tars3d_mjx.runtime.estimator import ComplementaryEstimator, leg_rotations
from tars3d_mjx.runtime.safety import check_limits, safe_targets
from tars3d_mjx.spec import TaskSpec, robot_limits

SAFE_STATES = ("hold", "torque_off")
# Where the observation's axle velocity and position come from: the estimator (as on the robot),
# or, on a backend that knows it (`sim`), the true state: the estimator's share of a sim-to-sim gap.
STATE_SOURCES = ("estimator", "truth")


def observe(spec: TaskSpec, est, meas, target_xy, last_action, mode: int | None = None) -> np.ndarray:
  """The policy's observation on the robot, through the env's own builder; a commanded policy's
  ends with the command of `mode` (modes.MODES index) at the policy's speed for it."""
  frame, axle, forward = obs_lib.heading_frame(np, est.rot)
  yaw, roll, pitch = obs_lib.frame_angles(np, est.rot, frame)
  hips = meas.joint_pos[: len(c.HIP_JOINTS)]
  if spec.up_kind == "axle":
    up = obs_lib.up_projection_axle(np, axle)
  else:
    up = obs_lib.up_projection_legs(np, np.stack([r[:, 2] for r in leg_rotations(est.rot, hips)]))
  to_target = target_xy - est.position[:2]
  direction = to_target / (np.linalg.norm(to_target) + 1e-9)
  inputs = obs_lib.ObservationInputs(
    base_height=est.position[2],
    lin_vel=frame @ est.lin_vel,
    ang_vel=frame @ est.omega,
    yaw=yaw,
    roll=roll,
    angle_to_target=np.arctan2(to_target[1], to_target[0]) - yaw,
    up_proj=up,
    heading_proj=forward[:2] @ direction,
    base_pitch=pitch,
    dof_pos_scaled=obs_lib.unscale(np, meas.joint_pos, spec.ctrl_low, spec.ctrl_high),
    dof_vel=meas.joint_vel,
    last_action=last_action,
  )
  obs = obs_lib.build_observation(np, inputs, spec.angular_velocity_scale, spec.dof_vel_scale)
  if spec.takes_command:
    if mode is None:
      raise ValueError("this policy takes a mode command: give a mode schedule (e.g. walk:5,roll:5)")
    obs = np.concatenate([obs, modes.command_vector(np, mode, spec.command_speeds_m_s[mode])])
  return obs.astype(np.float32)


def check_fault(
  meas, period_start_s: float | None, now_s: float | None, max_imu_age_s: float, max_overrun_s: float
) -> str:
  """Why this period must go to the safe state ('' if it need not): a bus fault reported by
  the backend, an IMU sample older than max_imu_age_s, or a period that overran its deadline."""
  if not meas.ok:
    return meas.fault or "bus fault"
  if meas.imu_stamp_s is not None and meas.t_s - meas.imu_stamp_s > max_imu_age_s:
    return f"stale IMU: {1e3 * (meas.t_s - meas.imu_stamp_s):.0f} ms old"
  if period_start_s is not None and now_s - period_start_s > c.CONTROL_DT_S + max_overrun_s:
    return f"missed deadline: period took {1e3 * (now_s - period_start_s):.1f} ms"
  return ""


class _StreamLog:
  """The run's log as JSON lines, written as the loop runs (flushed every `flush_every` lines),
  so that whatever ends the run, the periods before it are on disk."""

  def __init__(self, path, flush_every: int = 10):
    self._file = open(path, "w") if path is not None else None
    self._flush_every = flush_every
    self._lines = 0

  def write(self, record: dict) -> None:
    if self._file is None:
      return
    self._file.write(json.dumps(record) + "\n")
    self._lines += 1
    if self._lines % self._flush_every == 0:
      self._file.flush()

  def close(self) -> None:
    if self._file is not None:
      self._file.flush()
      self._file.close()
      self._file = None


def command_safe_state(backend, targets, safe_state: str) -> str:
  """Command the safe state now: `torque_off` disables the servos, `hold` writes the last safe
  targets. Returns what was done; a backend that fails here is tried with torque off."""
  try:
    if safe_state == "torque_off":
      backend.torque_off()
      return "torque_off"
    backend.write(targets)
    return "hold"
  except Exception:
    backend.torque_off()
    return "torque_off"


def run(
  policy,
  backend,
  spec: TaskSpec,
  duration_s: float,
  realtime: bool = False,
  safe_state: str = "hold",
  log_path=None,
  status=None,
  max_imu_age_s: float = 0.05,
  max_overrun_s: float = 0.02,
  escalate_after_s: float = 0.5,
  mode_schedule=None,
  state: str = "estimator",
) -> dict:
  """Run the loop for duration_s; returns a summary (speed, jitter, faults).

  Targets stay inside the robot's own limits (`spec.robot_limits`, intersected with the
  policy's), whatever the policy outputs. On a fault the loop commands the safe state in the
  same period: `hold` keeps the last safe targets (and keeps running, recovering when the fault
  clears, until it has lasted `escalate_after_s`: then torque off and stop); `torque_off`
  disables the servos and stops. Each fault is logged with its reason. However the loop ends
  (its duration, a fault, an exception, Ctrl-C or SIGTERM raised as an exception), it commands
  the safe state before returning or raising; the log (`log_path`, JSON lines) is written as
  it runs and ends with the summary.

  A commanded policy (`spec.takes_command`) follows `mode_schedule` (`modes.parse_schedule`'s
  ((mode, seconds), ...)); the summary then holds each transition and its time, from the mode
  the measured hips perform. The safety layer and rate limits apply during a fold as always.

  `state="truth"` (a backend with `ground_truth`, i.e. `sim`) replaces the estimated axle velocity
  and position with the true ones; orientation and rates still come from the IMU reading."""
  if safe_state not in SAFE_STATES:
    raise ValueError(f"unknown safe state {safe_state!r}; valid: {', '.join(SAFE_STATES)}")
  if state not in STATE_SOURCES:
    raise ValueError(f"unknown state source {state!r}; valid: {', '.join(STATE_SOURCES)}")
  if state == "truth" and not hasattr(backend, "ground_truth"):
    raise ValueError(
      f"state='truth' needs a backend that knows the true state (sim); {type(backend).__name__} does not"
    )
  if not (escalate_after_s > 0):
    raise ValueError(f"escalate_after_s = {escalate_after_s} must be positive")
  if spec.takes_command and not mode_schedule:
    raise ValueError("this policy takes a mode command: give a mode schedule (e.g. walk:5,roll:5)")
  if mode_schedule and not spec.takes_command:
    raise ValueError("a mode schedule was given, but this policy takes no mode command (a transform policy does)")
  limits = robot_limits()
  low, high = np.maximum(spec.ctrl_low, limits.low), np.minimum(spec.ctrl_high, limits.high)
  max_step = np.minimum(spec.max_step, limits.max_step)
  check_limits(low, high, max_step)
  steps = int(round(duration_s / c.CONTROL_DT_S))
  faults = []
  for _attempt in range(10):  # the starting pose must be read: nothing is commanded before it
    first = backend.read()
    if first.ok:
      break
    faults.append({"step": -1, "t": first.t_s, "fault": first.fault, "action": "wait"})
    time.sleep(c.CONTROL_DT_S)
  else:
    raise ConnectionError(f"no valid reading in 10 tries: {faults[-1]['fault']}")
  targets, _ = safe_targets(first.joint_pos, first.joint_pos, low, high, max_step)
  truth0 = backend.ground_truth() if hasattr(backend, "ground_truth") else None
  start_xy = truth0["centre"][:2] if truth0 else np.zeros(2)
  estimator = ComplementaryEstimator(start_xy=tuple(start_xy))
  target_xy = start_xy + spec.target_distance_m * spec.target_dir
  last_action = np.zeros(len(targets))
  stacked = None  # the last observation with its history (observation.stack_history)
  periods = []
  log = _StreamLog(log_path)
  ended = {"reason": "duration", "safe_state": None}
  fault_since = None
  tick = time.perf_counter()
  period_start = None
  commanded, performed, positions = [], [], []  # per period of a commanded run
  try:
    for k in range(steps):
      meas = backend.read()
      now = time.perf_counter()
      reason = check_fault(meas, period_start if realtime else None, now, max_imu_age_s, max_overrun_s)
      period_start = now
      if reason:
        fault_since = meas.t_s if fault_since is None else fault_since
        lasting = meas.t_s - fault_since >= escalate_after_s
        action = "torque_off" if safe_state == "torque_off" or lasting else "hold"
        faults.append({"step": k, "t": meas.t_s, "fault": reason, "action": action})
        log.write({"t": meas.t_s, "fault": reason, "action": action})
        if action == "torque_off":
          ended.update(reason=f"fault: {reason}" + (f" for {escalate_after_s:g} s" if lasting else ""))
          break
        backend.write(targets)  # hold the last safe targets
      else:
        fault_since = None
        est = estimator.update(meas)
        if state == "truth":
          truth = backend.ground_truth()
          est = dataclasses.replace(est, lin_vel=truth["lin_vel"], position=truth["centre"])
        mode = modes.schedule_at(mode_schedule, k * c.CONTROL_DT_S) if mode_schedule else None
        obs = stacked = obs_lib.stack_history(
          np, observe(spec, est, meas, target_xy, last_action, mode), stacked, spec.obs_history_steps
        )
        if mode is not None:
          commanded.append(mode)
          performed.append(int(modes.performed(np, np.asarray(meas.joint_pos))))
          if truth0:
            positions.append(backend.ground_truth()["centre"][:2] @ spec.target_dir)
        action = np.asarray(policy(obs), float) if np.all(np.isfinite(obs)) else np.full(len(targets), np.nan)
        desired = actions_lib.action_to_target(
          np, action, targets, low, high, spec.locked_mask, spec.locked_value, max_step
        )
        targets, held = safe_targets(desired, targets, low, high, max_step)
        if held:
          faults.append({"step": k, "fault": "non-finite observation or action", "action": "hold"})
        else:
          last_action = np.clip(action, -1, 1)
        backend.write(targets)
        log.write({"t": meas.t_s, "obs": obs.tolist(), "action": last_action.tolist(), "targets": targets.tolist()})
      if hasattr(backend, "advance"):
        backend.advance()
      if realtime:
        tick += c.CONTROL_DT_S
        time.sleep(max(0.0, tick - time.perf_counter()))
      now = time.perf_counter()
      periods.append(now)
      if status is not None and k % 10 == 0 and not reason:
        status(f"t={meas.t_s:6.2f}s  v={est.lin_vel[0]:+.2f} m/s  faults={len(faults)}")
  except BaseException as e:  # an exception, Ctrl-C (KeyboardInterrupt), SIGTERM raised by the CLI
    ended["reason"] = f"{type(e).__name__}: {e}"
    ended["safe_state"] = command_safe_state(backend, targets, safe_state)
    log.write({"ended": ended, "faults": faults})
    log.close()
    raise
  ended["safe_state"] = command_safe_state(
    backend, targets, "torque_off" if ended["reason"] != "duration" else safe_state
  )
  truth1 = backend.ground_truth() if hasattr(backend, "ground_truth") else None
  period = np.diff(np.array(periods)) if len(periods) > 1 else np.zeros(1)
  summary = {
    "steps": steps,
    "faults": faults,
    "ended": ended,
    "period_p99_ms": float(np.percentile(period, 99) * 1e3),
    "jitter_p99_ms": float(np.percentile(np.abs(period - c.CONTROL_DT_S), 99) * 1e3) if realtime else None,
  }
  if mode_schedule:
    summary["transitions"] = modes.transitions(commanded, performed, c.CONTROL_DT_S)
    if len(positions) > 1:
      speed = np.diff(positions) / c.CONTROL_DT_S  # forward speed over each period, by its command
      summary["speed_by_mode_m_s"] = {
        name: float(speed[np.asarray(commanded[:-1]) == i].mean())
        for i, name in enumerate(modes.MODES)
        if np.any(np.asarray(commanded[:-1]) == i)
      }
  if truth0 and truth1:
    summary["forward_speed_m_s"] = float((truth1["centre"][:2] - truth0["centre"][:2]) @ spec.target_dir / duration_s)
  log.write({"summary": summary})
  log.close()
  return summary
