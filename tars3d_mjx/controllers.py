"""Scripted, model-based controllers that act through the env's observation and action spaces.

`wheel_roll_action`: the rolling pattern. Outer hips at 90 deg make each side an 8-spoke
rimless wheel of four 45 deg arcs; the inner hip holds the phase between the two wheels (0 by
default: the gaps coincide and the robot vaults over the corners like the paper's double
rimless wheel). Each near-vertical (stance) leg slides its foot frame so that its contact moves
behind the axle, and each near-horizontal leg carries its frame forward: the centre of mass
leads the contact and gravity torques the wheel forward (the CoG shift of the paper's rolling
gait). Legs in between return to the middle so that a leading plate is never extended when it
lands. The defaults come from small grids over phase, zone widths and shift
(experiments/roll_pattern_grid.py); the slides are rate-limited by the env like any action.

`compass_walk_action`: the curved-foot compass walk, the outer and inner pairs as the two legs
(state: `CompassWalkMemory`, which pair stands). Measured in the MJX `walk` env by
experiments/scripted_walk.py (experiments/README.md).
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


def wheel_roll_action(xp, obs, shift_m=0.015, phase_rad=0.0, stance_sin=0.6, carry_sin=0.97):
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
  """The scripted compass walk's settings (see `compass_walk_action`); angles rad, lengths m.

  The defaults are the rounded final mean of a 4-generation cross-entropy search from hand-set
  values (experiments/walk_search.json; `speed`, `band`, `lag_s`, `ahead`, `extend`, `start_tol`
  were not searched).

  "Extension" is how far a pair's frames push its bottom soles out from the axle: a slide of -e
  (a positive slide shortens the bottom spoke, constants.py)."""

  swap_angle: float = 0.34  # the pairs swap once the stance foot is this far behind vertical ...
  ahead: float = 0.5  # ... and the swing foot at least ahead * swap_angle in front
  together: float = 0.105  # for this much stance turn after a swap and before the next, the
  # pairs turn as one (no scissor: the swing lifts and lands)
  lift: float = 0.0084  # the swing pair's soles retract this far (clears the servo sag)
  lower_at: float = -0.67  # the swing lands once the scissor is past this fraction (-1 = end)
  extend: float = 0.0  # the stance soles' extension with the foot ahead ...
  push: float = 0.0119  # ... plus up to this much more as the foot goes behind (the CoG pump)
  speed: float = 0.18  # the pump's set speed (m/s): full push below speed - band, none at it,
  band: float = 0.1  # and the same extension with the foot ahead (a brake) above it
  retract: float = 0.23  # below speed, the stance soles retract by up to retract * push while
  # the foot is ahead (that moves the arc's centre behind the axle too)
  lag_s: float = 0.045  # hips aim at the stance angle this far ahead (servo lag kv / kp)
  start_tol: float = 0.05  # at the start, the rear pair extends once the split is this close
  start_gain: float = 0.058  # m/rad: extension that keeps the start split even about vertical
  split_s: float = 0.8  # the start split opens over this long, for the loading to keep it even


class CompassWalkMemory(NamedTuple):
  """What the compass walk remembers between control steps."""

  stance_outer: object  # bool: the outer pair (L1, L4) stands
  walking: object  # bool: past the first swap (before it: the start)
  last_stance: object  # the stance foot's angle at the last step (rad), for its rate
  clock: object  # s since the episode began (stops at the first swap)


def compass_walk_memory(xp=None) -> CompassWalkMemory:
  """The state at an episode's start: the inner pair will stand first (it ends up behind)."""
  xp = xp or __import__("numpy")
  return CompassWalkMemory(xp.asarray(False), xp.asarray(False), xp.asarray(0.0), xp.asarray(0.0))


def compass_walk_action(xp, obs, mem: CompassWalkMemory, p: CompassWalkParams = CompassWalkParams(), dt=c.CONTROL_DT_S):
  """([..., 7] actions, new memory) of the curved-foot compass walk.

  The outer pair (L1, L4) and the inner pair (L2, L3) are the two legs of a compass walker
  (hips q1 = inner - outer, q2 = 0, q3 = outer - inner). With the soles centred on the axle the
  stance pair is a rocker with the contact under the axle, so a stance needs no impact and the
  robot's momentum carries it; the hips only move the swing pair from behind to ahead:
  * swing target (foot angle, + ahead) as a cubic of the stance angle s = phi / (swap - together):
    f(s) = -(2 swap + together) s + swap s^3 for |s| < 1, which starts and ends at the slope +1
    of the pairs turning together (so the hips reverse the swing smoothly, with no jerk at the
    swap) and meets the swing at -swap - together / +swap + together at the ends; beyond them
    the pairs turn as one while the swing lifts or lands.
  * slides: the swing soles retract by `lift` through the scissor and land once it is past
    `lower_at`; the stance soles extend by `extend + push * g * clip(-s, 0, 1)`, so that, once
    the foot is behind, the arc's centre (and the contact under it) is behind the centre of mass
    and gravity drives the robot on: the CoG shift of the scripted roll, and the level-ground
    lengthening of the Asano walker. g = clip((speed - v) / band, 0, 1) holds the speed; above
    `speed` the soles extend while the foot is ahead instead, and gravity brakes.
  * the pairs swap when the stance foot is `swap_angle` behind vertical and the swing foot
    `ahead * swap_angle` in front (both soles under the axle then: the span is 22.5 deg).
  * start: from the env's reset (all legs vertical) the hips open the split to
    2 swap - together, outer pair in front, over `split_s` s. Meanwhile all soles stay at
    `extend`, except that the pair ahead of its place is loaded (extended) and the other one
    unloaded, so that the split stays even about vertical. (The hips turn whichever pair is
    unloaded; a split opened at full hip speed came out uneven and left half the random starts
    standing still.) Once split, the inner (rear) pair extends by `extend + push` and the robot
    rolls forward on it until the first swap, where the walk begins.
  * speed: the pump's speed is the stance rocker's, sole radius x the stance foot's rate, from the
    IMU pitch and the encoders. It is not the observation's velocity, which on the robot comes
    from the estimator and drifts while walking (in the runtime's sim backend the walk
    over-pumped on it and fell).
  """
  phi = -leg_angles(xp, obs)  # each leg's foot angle, + ahead of the axle
  p_out, p_in = 0.5 * (phi[..., 0] + phi[..., 3]), 0.5 * (phi[..., 1] + phi[..., 2])
  span = p.swap_angle - p.together
  split = p.swap_angle - 0.5 * p.together
  stance_outer = mem.stance_outer
  p_st, p_sw = xp.where(stance_outer, p_out, p_in), xp.where(stance_outer, p_in, p_out)
  swap = (p_st <= -p.swap_angle) & (p_sw >= p.ahead * p.swap_angle)
  walking = mem.walking | swap  # the start ends with the first swap
  stance_outer = xp.where(swap, ~stance_outer, stance_outer)
  p_st = xp.where(stance_outer, p_out, p_in)
  rate = xp.where(swap | ~mem.walking, 0.0, (p_st - mem.last_stance) / dt)
  s = (p_st + rate * p.lag_s) / span
  cubic = -(2.0 * p.swap_angle + p.together) * s + p.swap_angle * s**3
  ends = span * s - 2.0 * p.swap_angle * xp.sign(s)  # turning together beyond the scissor
  f = xp.where(xp.abs(s) < 1.0, cubic, ends)
  # Before the walk: the start split opens over split_s, the outer pair ahead.
  clock = xp.where(walking, mem.clock, mem.clock + dt)
  opening = xp.clip(clock / p.split_s, 0.0, 1.0)
  rel = xp.where(
    walking, xp.where(stance_outer, f - p_st, p_st - f), -2.0 * split * opening
  )  # inner - outer foot angle
  q1 = -rel  # leg angle theta = -phi: q1 = theta_inner - theta_outer
  hips = xp.stack([q1, 0.0 * q1, -q1], axis=-1) / c.HIP_RANGE_RAD
  sw_ext = xp.where(s > p.lower_at, -p.lift, p.extend)
  # Forward speed from the stance rocker's roll (the sole's radius x the stance foot's rate), not
  # the observation's velocity: on the robot that is the estimator's, which drifts while walking.
  v = -c.ARC_RADIUS_M * rate
  gain = xp.clip((p.speed - v) / p.band, -1.0, 1.0)
  st_ext = p.extend + p.push * xp.where(gain > 0.0, gain * xp.clip(-s, -p.retract, 1.0), -gain * xp.clip(s, 0.0, 1.0))
  # The start: the hips turn whichever pair is unloaded, so the split is kept even by loading
  # (extending) the pair that is ahead of its place and unloading the other.
  asym = p_out + p_in  # 0 when split evenly about vertical
  even = xp.clip(p.start_gain * asym, -p.lift, p.lift)
  split_reached = (xp.abs((p_out - p_in) - 2.0 * split) < p.start_tol) & (xp.abs(asym) < p.start_tol)
  st_ext = xp.where(walking, st_ext, p.extend - even + p.push * split_reached)  # the inner pair
  sw_ext = xp.where(walking, sw_ext, p.extend + even)
  outer = xp.asarray([1.0, 0.0, 0.0, 1.0])
  in_stance = xp.where(stance_outer[..., None], outer, 1.0 - outer)
  ext = in_stance * st_ext[..., None] + (1.0 - in_stance) * sw_ext[..., None]
  action = xp.concatenate([hips, slide_to_action(-ext)], axis=-1)
  return action, CompassWalkMemory(stance_outer, walking, p_st, clock)
