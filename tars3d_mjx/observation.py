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
  ("base_height", 1),  # m, axle centre above the world origin plane
  ("lin_vel", 3),  # m/s, axle centre, heading frame
  ("ang_vel", 3),  # rad/s x angular_velocity_scale, IMU leg, heading frame
  ("yaw", 1),  # rad, heading of the forward axis
  ("roll", 1),  # rad, axle tilt (left side up positive)
  ("angle_to_target", 1),  # rad, target bearing minus yaw
  ("up_proj", 1),  # task's uprightness in [-1, 1]
  ("heading_proj", 1),  # forward axis . direction to target
  ("base_pitch_sin", 1),  # sin of the IMU leg's rotation about the axle
  ("base_pitch_cos", 1),
  ("dof_pos", len(c.ACTUATED_JOINTS)),  # joint positions scaled to [-1, 1] over their ranges
  ("dof_vel", len(c.ACTUATED_JOINTS)),  # rad/s or m/s x dof_vel_scale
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

  base_height: object  # [...]
  lin_vel: object  # [..., 3] heading frame
  ang_vel: object  # [..., 3] heading frame
  yaw: object  # [...]
  roll: object  # [...]
  angle_to_target: object  # [...]
  up_proj: object  # [...]
  heading_proj: object  # [...]
  base_pitch: object  # [...]
  dof_pos_scaled: object  # [..., 7]
  dof_vel: object  # [..., 7]
  last_action: object  # [..., 7]


def wrap_angle(xp, x):
  return xp.arctan2(xp.sin(x), xp.cos(x))


def build_observation(xp, inputs: ObservationInputs, angular_velocity_scale: float, dof_vel_scale: float):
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


def stack_history(xp, frame, previous, history_steps: int):
  """The policy's observation with `history_steps` earlier frames, newest first:
  [..., (history_steps + 1) x frame size]. `previous` is the last such stack, or None at an
  episode's start, where every earlier frame is this one. The env and the robot runtime both
  stack through here, so the policy sees the same history in training and on the robot."""
  if history_steps == 0:
    return frame
  if previous is None:
    return xp.concatenate([frame] * (history_steps + 1), axis=-1)
  return xp.concatenate([frame, previous[..., : history_steps * frame.shape[-1]]], axis=-1)


def check_history_steps(value) -> int:
  """`obs.history_steps` as an int, or a ValueError naming the bad value."""
  if isinstance(value, bool) or int(value) != value or value < 0:
    raise ValueError(f"obs.history_steps = {value!r} must be a whole number >= 0 (0: the current observation only)")
  return int(value)


def base_pitch(xp, obs):
  """The IMU leg's rotation about the axle (rad, in (-pi, pi]), read back from observations
  [..., OBS_SIZE]."""
  return xp.arctan2(obs[..., OBS_SLICES["base_pitch_sin"]], obs[..., OBS_SLICES["base_pitch_cos"]])[..., 0]


def unscale(xp, q, lower, upper):
  """Joint positions mapped from [lower, upper] to [-1, 1] (IsaacLab `unscale`)."""
  return (2.0 * q - upper - lower) / (upper - lower)


# ---------------------------------------------------------------- kinematics shared by env and runtime
def heading_frame(xp, imu_rot):
  """(frame [3, 3] rows forward/axle/up, axle [3], forward [3]) from the IMU leg's rotation
  matrix [3, 3] (columns: its x, y = axle, z axes in the world)."""
  axle = imu_rot[:, 1]
  forward = xp.cross(axle, xp.array([0.0, 0.0, 1.0]))
  forward = forward / (xp.linalg.norm(forward) + 1e-9)
  up_b = xp.cross(forward, axle)
  return xp.stack([forward, axle, up_b]), axle, forward


def frame_angles(xp, imu_rot, frame):
  """(yaw, roll, pitch): heading of the forward axis, axle tilt, IMU leg's turn about the axle."""
  forward, axle, up_b = frame[0], frame[1], frame[2]
  yaw = xp.arctan2(forward[1], forward[0])
  roll = xp.arctan2(axle[2], xp.linalg.norm(axle[:2]))
  pitch = xp.arctan2(imu_rot[:, 2] @ forward, imu_rot[:, 2] @ up_b)
  return yaw, roll, pitch


def up_projection_legs(xp, legs_z):
  """Walking: the sign-aligned mean leg axis (the compass walker's hip bisector) . world z.
  The robot is top/bottom symmetric, so each leg counts with the sign that matches L1."""
  signs = xp.where(legs_z @ legs_z[0] >= 0.0, 1.0, -1.0)
  mean = xp.sum(legs_z * signs[:, None], axis=0)
  mean = mean * xp.where(mean[2] >= 0.0, 1.0, -1.0)
  return mean[2] / (xp.linalg.norm(mean) + 1e-9)


def up_projection_axle(xp, axle):
  """Rolling: the cosine of the axle's tilt from horizontal."""
  return xp.linalg.norm(axle[:2])
