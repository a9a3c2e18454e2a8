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

`compass_walk_action`: the curved-foot compass walk, the outer and inner pairs as the two legs.
It keeps one bit of state (which pair stands). It does not walk yet: with the settings found so
far it stands or falls (benchmarks/RESULTS.md, "Scripted curved-foot walking").
"""

from __future__ import annotations

from typing import NamedTuple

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


# ------------------------------------------------------------------ curved-foot compass walk
class CompassWalkParams(NamedTuple):
  """The scripted compass walk's settings (see `compass_walk_action`); angles rad, slides m."""
  sign: float = -1.0        # which way of turning about the axle is forward (+x)
  step: float = 0.2         # the pairs swap once the stance pair has turned this far past vertical ...
  ahead: float = 0.5        # ... and the swing pair is at least ahead * step ahead of vertical
  lead: float = 0.0         # the swing pair's target: -swing_gain * stance angle + sign * lead
  swing_gain: float = 1.0   # 1: the swing pair mirrors the stance pair (the compass gait)
  lift: float = 0.005       # the swing pair's frames retract this far, so its soles clear the floor
  push: float = 0.013       # the stance frames' extension at the swap angle ...
  push0: float = 0.0        # ... about this offset at vertical


def compass_walk_action(xp, obs, stance_outer, p: CompassWalkParams = CompassWalkParams()):
  """([..., 7] actions, new stance_outer) of the curved-foot compass walk.

  The outer pair (L1, L4) and the inner pair (L2, L3) are the two legs of a compass walker
  (hips q1 = phi, q2 = 0, q3 = -phi); `stance_outer` ([...] bool) says which pair stands. The
  stance frames follow the stance angle, retracted while the foot is ahead of the axle and
  extended once it is behind, so that the contact stays behind the centre of mass and gravity
  drives the walker on (the CoG shift of the scripted roll; the level-ground lengthening of the
  Asano walker). The swing pair mirrors the stance pair with its frames lifted; the pairs swap
  when the stance pair has turned `step` past vertical with the swing pair planted ahead.
  """
  beta = leg_angles(xp, obs)
  b_out, b_in = 0.5 * (beta[..., 0] + beta[..., 3]), 0.5 * (beta[..., 1] + beta[..., 2])
  b_st = xp.where(stance_outer, b_out, b_in)
  b_sw = xp.where(stance_outer, b_in, b_out)
  # Without the swing pair's condition the pairs swap back and forth every step once both lean
  # past `step` (seen in the sim: 900 swaps in 10 s, standing still).
  swap = (p.sign * b_st > p.step) & (p.sign * b_sw < -p.ahead * p.step)
  stance_outer = xp.where(swap, ~stance_outer, stance_outer)
  b_st = xp.where(stance_outer, b_out, b_in)
  target = -p.swing_gain * b_st + p.sign * p.lead
  phi = xp.where(stance_outer, target - b_out, b_in - target)
  hips = xp.stack([phi, 0.0 * phi, -phi], axis=-1) / c.HIP_RANGE_RAD
  outer = xp.asarray([1.0, 0.0, 0.0, 1.0])
  in_stance = xp.where(stance_outer[..., None], outer, 1.0 - outer)
  stance_slide = p.push0 + p.push * xp.clip(p.sign * b_st / p.step, -1.0, 1.0)
  slide = in_stance * stance_slide[..., None] - (1.0 - in_stance) * p.lift
  return xp.concatenate([hips, slide_to_action(slide)], axis=-1), stance_outer
