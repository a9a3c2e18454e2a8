"""What a policy needs to know of its task and action mapping, in one record: the env builds
it, `tars3d export` writes it into the policy file, and the robot runtime reads it back.
numpy only, so the robot side loads it without jax."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

UP_KINDS = ("legs", "axle")  # walk: a leg pointing up; roll: the axle horizontal


@dataclass(frozen=True)
class TaskSpec:
  """The task facts and the action mapping of one env (arrays over the actuated joints, [7])."""

  joint_names: tuple  # actuated joints, in action order
  ctrl_low: np.ndarray  # joint target range (the actuators' ctrlrange, equal to the joint ranges)
  ctrl_high: np.ndarray
  max_step: np.ndarray  # rate limit per control step (rad or m)
  locked_mask: np.ndarray  # hips held at fixed targets (the roll prior)
  locked_value: np.ndarray
  up_kind: str  # one of UP_KINDS
  target_dir: np.ndarray  # [2] unit direction of the far target
  target_distance_m: float
  angular_velocity_scale: float
  dof_vel_scale: float
  control_dt_s: float
  # A commanded policy's target speed per mode (modes.MODES: walk, roll; m/s); empty for a
  # single-task policy. Files exported before the command existed lack it.
  command_speeds_m_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
  # Earlier frames the policy's observation ends with (observation.stack_history; the env's
  # obs.history_steps); files exported before the history existed lack it: 0.
  obs_history_steps: int = 0

  @property
  def takes_command(self) -> bool:
    """Whether the policy's observation ends with the mode command (modes.COMMAND_LAYOUT)."""
    return np.asarray(self.command_speeds_m_s).size > 0

  def __post_init__(self):
    if self.up_kind not in UP_KINDS:
      raise ValueError(f"up_kind {self.up_kind!r}; valid: {', '.join(UP_KINDS)}")

  def to_arrays(self) -> dict[str, np.ndarray]:
    """The record as numpy arrays, one per field (an .npz file's entries)."""
    return {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)}

  @classmethod
  def from_arrays(cls, data) -> "TaskSpec":
    """From a mapping of arrays (e.g. an opened .npz); raises KeyError naming a missing field
    (a field with a default may be missing)."""
    kinds = {
      "joint_names": lambda a: tuple(a.tolist()),
      "locked_mask": lambda a: np.asarray(a, bool),
      "up_kind": str,
      "target_distance_m": float,
      "angular_velocity_scale": float,
      "dof_vel_scale": float,
      "control_dt_s": float,
      "obs_history_steps": int,
    }
    names = set(data.keys() if hasattr(data, "keys") else data.files)
    return cls(
      **{
        f.name: kinds.get(f.name, np.asarray)(data[f.name])
        for f in dataclasses.fields(cls)
        if f.name in names or f.name in REQUIRED_FIELDS
      }
    )


FIELDS = tuple(f.name for f in dataclasses.fields(TaskSpec))
REQUIRED_FIELDS = tuple(
  f.name
  for f in dataclasses.fields(TaskSpec)
  if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
)


@dataclass(frozen=True)
class RobotLimits:
  """The robot's own limits over the actuated joints [7]: what any policy may command."""

  low: np.ndarray  # joint ranges (rad for hips, m for slides)
  high: np.ndarray
  max_step: np.ndarray  # one control period at the servo's no-load speed / the shank speed
  control_dt_s: float


def check_same_action_mapping(theirs: TaskSpec, mine: TaskSpec, where: str, whose: str = "the env's") -> None:
  """Raise ValueError unless `theirs` (a policy's) maps actions onto joint targets as `mine`
  does: the same joint names, target ranges, rate limits and control period."""
  if tuple(theirs.joint_names) != tuple(mine.joint_names):
    raise ValueError(f"{where}: its policy drives {theirs.joint_names}, {whose} {mine.joint_names}")
  for key in ("ctrl_low", "ctrl_high", "max_step"):
    if not np.allclose(getattr(theirs, key), getattr(mine, key), atol=1e-6):
      raise ValueError(
        f"{where}: its action mapping's {key} {np.round(getattr(theirs, key), 4).tolist()} differs from "
        f"{whose} {np.round(getattr(mine, key), 4).tolist()}"
      )
  if abs(theirs.control_dt_s - mine.control_dt_s) > 1e-9:
    raise ValueError(f"{where}: its control period {theirs.control_dt_s} s differs from {whose} {mine.control_dt_s} s")


def robot_limits() -> RobotLimits:
  """The limits from the robot's numbers (constants.py), the same the MJCF model is built from."""
  from tars3d_mjx import constants as c

  hips, slides = len(c.HIP_JOINTS), len(c.SLIDE_JOINTS)
  low = np.array([-c.HIP_RANGE_RAD] * hips + [c.SLIDE_RANGE_M[0]] * slides)
  high = np.array([c.HIP_RANGE_RAD] * hips + [c.SLIDE_RANGE_M[1]] * slides)
  speed = np.array([c.SERVO_NO_LOAD_SPEED_RAD_S] * hips + [c.SHANK_SPEED_M_S] * slides)
  return RobotLimits(low, high, speed * c.CONTROL_DT_S, c.CONTROL_DT_S)


def check_against_robot(spec: TaskSpec, limits: RobotLimits | None = None, tol: float = 1e-6) -> None:
  """Raise ValueError naming the first field of `spec` that the robot's limits do not allow:
  the joint names and order, target ranges outside the joint ranges, rate limits above the
  servo speeds, locked values outside the ranges, a control period other than the robot's."""
  from tars3d_mjx import constants as c

  limits = limits or robot_limits()
  n = len(limits.low)
  if tuple(spec.joint_names) != tuple(c.ACTUATED_JOINTS):
    raise ValueError(f"joint_names {tuple(spec.joint_names)} are not the robot's {tuple(c.ACTUATED_JOINTS)}")
  arrays = {"ctrl_low": spec.ctrl_low, "ctrl_high": spec.ctrl_high, "max_step": spec.max_step}
  arrays.update(locked_mask=spec.locked_mask, locked_value=spec.locked_value)
  for name, value in arrays.items():
    value = np.asarray(value)
    if value.shape != (n,):
      raise ValueError(f"{name} has shape {value.shape}; the robot has {n} actuated joints")
    if value.dtype != bool and not np.all(np.isfinite(value)):
      raise ValueError(f"{name} {value.tolist()} is not finite")
  checks = (
    ("ctrl_low", spec.ctrl_low < limits.low - tol, "below the joint range's low end", limits.low),
    ("ctrl_high", spec.ctrl_high > limits.high + tol, "above the joint range's high end", limits.high),
    ("ctrl_high", spec.ctrl_high <= spec.ctrl_low, "not above ctrl_low", spec.ctrl_low),
    ("max_step", spec.max_step > limits.max_step + tol, "above one period at the servo speeds", limits.max_step),
    ("max_step", spec.max_step <= 0, "not positive", np.zeros(n)),
  )
  for name, bad, why, bound in checks:
    if np.any(bad):
      i = int(np.argmax(bad))
      value = np.asarray(getattr(spec, name))[i]
      raise ValueError(f"{name}[{spec.joint_names[i]}] = {value:.6g} is {why} ({float(bound[i]):.6g})")
  held = np.asarray(spec.locked_mask, bool)
  outside = held & ((spec.locked_value < spec.ctrl_low - tol) | (spec.locked_value > spec.ctrl_high + tol))
  if np.any(outside):
    i = int(np.argmax(outside))
    raise ValueError(f"locked_value[{spec.joint_names[i]}] = {spec.locked_value[i]:.6g} is outside its range")
  if abs(spec.control_dt_s - limits.control_dt_s) > 1e-9:
    raise ValueError(
      f"control_dt_s = {spec.control_dt_s:g}: the robot runs at {1 / limits.control_dt_s:g} Hz "
      f"({limits.control_dt_s:g} s)"
    )
  for name in ("target_distance_m", "angular_velocity_scale", "dof_vel_scale"):
    value = getattr(spec, name)
    if not (np.isfinite(value) and value > 0):
      raise ValueError(f"{name} = {value} must be positive and finite")
  if not 0 <= spec.obs_history_steps <= 100:
    raise ValueError(f"obs_history_steps = {spec.obs_history_steps} must be in 0..100")
  speeds = np.asarray(spec.command_speeds_m_s, float)
  if speeds.size and (speeds.shape != (2,) or not np.all(np.isfinite(speeds)) or np.any(speeds < 0)):
    raise ValueError(f"command_speeds_m_s {speeds.tolist()} must be two speeds >= 0 (walk, roll) or empty")
  direction = np.asarray(spec.target_dir, float)
  if direction.shape != (2,) or not np.all(np.isfinite(direction)) or abs(np.linalg.norm(direction) - 1) > 1e-3:
    raise ValueError(f"target_dir {direction.tolist()} is not a unit vector in the plane")
