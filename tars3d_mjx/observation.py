"""The ONE observation builder, shared by the MJX envs (jax.numpy) and the robot runtime (numpy).

Layout (IsaacLab `LocomotionEnv`, adapted): the base is the axle, seen in the heading frame
(x forward = axle x up, y = axle, z = x cross y), plus the IMU leg's pitch about the axle, which
a rolling robot needs because nothing else tells it the wheels' phase.
"""

from __future__ import annotations

from typing import NamedTuple

from tars3d_mjx import constants as c

# (name, size) in order; `OBS_SLICES` gives each field's slice in the observation vector.
OBS_LAYOUT = (
    ("base_height", 1),       # m, axle centre above the world origin plane
    ("lin_vel", 3),           # m/s, axle centre, heading frame
    ("ang_vel", 3),           # rad/s x angular_velocity_scale, IMU leg, heading frame
    ("yaw", 1),               # rad, heading of the forward axis
    ("roll", 1),              # rad, axle tilt (left side up positive)
    ("angle_to_target", 1),   # rad, target bearing minus yaw
    ("up_proj", 1),           # task's uprightness in [-1, 1]
    ("heading_proj", 1),      # forward axis . direction to target
    ("base_pitch_sin", 1),    # sin of the IMU leg's rotation about the axle
    ("base_pitch_cos", 1),
    ("dof_pos", len(c.ACTUATED_JOINTS)),   # joint positions scaled to [-1, 1] over their ranges
    ("dof_vel", len(c.ACTUATED_JOINTS)),   # rad/s or m/s x dof_vel_scale
    ("last_action", len(c.ACTUATED_JOINTS)),
)


def _slices():
  out, start = {}, 0
  for name, size in OBS_LAYOUT:
    out[name] = slice(start, start + size)
    start += size
  return out, start


OBS_SLICES, OBS_SIZE = _slices()


class ObservationInputs(NamedTuple):
  """Raw quantities an observation is built from; leading batch axes are allowed."""
  base_height: object      # [...]
  lin_vel: object          # [..., 3] heading frame
  ang_vel: object          # [..., 3] heading frame
  yaw: object              # [...]
  roll: object             # [...]
  angle_to_target: object  # [...]
  up_proj: object          # [...]
  heading_proj: object     # [...]
  base_pitch: object       # [...]
  dof_pos_scaled: object   # [..., 7]
  dof_vel: object          # [..., 7]
  last_action: object      # [..., 7]


def wrap_angle(xp, x):
  return xp.arctan2(xp.sin(x), xp.cos(x))


def build_observation(xp, inputs: ObservationInputs, angular_velocity_scale: float,
                      dof_vel_scale: float):
  """[..., OBS_SIZE] observation; `xp` is numpy or jax.numpy."""
  scalar = lambda v: xp.asarray(v)[..., None]
  parts = (
      scalar(inputs.base_height),
      xp.asarray(inputs.lin_vel),
      xp.asarray(inputs.ang_vel) * angular_velocity_scale,
      scalar(wrap_angle(xp, inputs.yaw)),
      scalar(wrap_angle(xp, inputs.roll)),
      scalar(wrap_angle(xp, inputs.angle_to_target)),
      scalar(inputs.up_proj),
      scalar(inputs.heading_proj),
      scalar(xp.sin(inputs.base_pitch)),
      scalar(xp.cos(inputs.base_pitch)),
      xp.asarray(inputs.dof_pos_scaled),
      xp.asarray(inputs.dof_vel) * dof_vel_scale,
      xp.asarray(inputs.last_action),
  )
  return xp.concatenate(parts, axis=-1)


def unscale(xp, q, lower, upper):
  """Joint positions mapped from [lower, upper] to [-1, 1] (IsaacLab `unscale`)."""
  return (2.0 * q - upper - lower) / (upper - lower)
