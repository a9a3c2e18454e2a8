"""Scripted, model-based controllers that act through the env's observation and action spaces.

`wheel_roll_action`: the rolling pattern. Outer hips at 90 deg make each side an 8-spoke
rimless wheel of four 45 deg arcs; the inner hip holds the phase between the two wheels (0 by
default: the gaps coincide and the robot vaults over the corners like the paper's double
rimless wheel). Each near-vertical (stance) leg slides its foot frame so that its contact moves
behind the axle, and each near-horizontal leg carries its frame forward: the centre of mass
leads the contact and gravity torques the wheel forward (the CoG shift of the paper's rolling
gait). Legs in between return to the middle so that a leading plate is never extended when it
lands. The defaults come from small grids over phase, zone widths and shift (recorded in
benchmarks/RESULTS.md); the slides are rate-limited by the env like any action.
"""

from __future__ import annotations


from tars3d_mjx import constants as c
from tars3d_mjx.observation import OBS_SLICES, base_pitch

N_HIPS = len(c.HIP_JOINTS)


def leg_angles(xp, obs):
  """Each leg's rotation about the axle from the heading frame's up axis, [..., 4] rad.

  L1's is the IMU pitch; each hip adds its angle along the chain L1 -> L2 -> L3 -> L4.
  """
  pitch = base_pitch(xp, obs)[..., None]
  hips = obs[..., OBS_SLICES["dof_pos"]][..., :N_HIPS] * c.HIP_RANGE_RAD  # hip ranges are symmetric
  return xp.concatenate([pitch, pitch + xp.cumsum(hips, axis=-1)], axis=-1)


def slide_to_action(d_m):
  lo, hi = c.SLIDE_RANGE_M
  return (2.0 * d_m - (lo + hi)) / (hi - lo)


def wheel_roll_action(xp, obs, shift_m=0.015, phase_rad=0.0, stance_sin=0.6,
                      carry_sin=0.97):
  """[..., 7] actions in [-1, 1] for the round-wheel rolling pattern (see the module doc).

  A leg within asin(stance_sin) of vertical is a stance leg; one within acos(carry_sin) of
  horizontal carries its frame forward; legs in between return their frame to the middle, so
  a leading foot plate is never extended when it lands.
  """
  beta = leg_angles(xp, obs)
  s = xp.sin(beta)
  stance = xp.abs(s) < stance_sin
  carry = xp.abs(s) > carry_sin
  slide = shift_m * xp.where(stance, -xp.clip(s / 0.2, -1.0, 1.0), xp.where(carry, xp.sign(s), 0.0))
  ones = xp.ones_like(s[..., 0])
  hips = xp.stack([ones * c.ROLL_OUTER_HIP_RAD, ones * phase_rad, ones * c.ROLL_OUTER_HIP_RAD], axis=-1)
  return xp.concatenate([hips / c.HIP_RANGE_RAD, slide_to_action(slide)], axis=-1)
