"""What a policy needs to know of its task and action mapping, in one record: the env builds
it, `tars3d export` writes it into the policy file, and the robot runtime reads it back.
numpy only, so the robot side loads it without jax."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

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

  def __post_init__(self):
    if self.up_kind not in UP_KINDS:
      raise ValueError(f"up_kind {self.up_kind!r}; valid: {', '.join(UP_KINDS)}")

  def to_arrays(self) -> dict[str, np.ndarray]:
    """The record as numpy arrays, one per field (an .npz file's entries)."""
    return {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)}

  @classmethod
  def from_arrays(cls, data) -> "TaskSpec":
    """From a mapping of arrays (e.g. an opened .npz); raises KeyError naming a missing field."""
    kinds = {
      "joint_names": lambda a: tuple(a.tolist()),
      "locked_mask": lambda a: np.asarray(a, bool),
      "up_kind": str,
      "target_distance_m": float,
      "angular_velocity_scale": float,
      "dof_vel_scale": float,
      "control_dt_s": float,
    }
    return cls(**{f.name: kinds.get(f.name, np.asarray)(data[f.name]) for f in dataclasses.fields(cls)})


FIELDS = tuple(f.name for f in dataclasses.fields(TaskSpec))
