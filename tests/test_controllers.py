"""The scripted compass walk's logic, on numpy observations (no physics)."""

import numpy as np

from tars3d_mjx import constants as c
from tars3d_mjx import controllers
from tars3d_mjx.observation import OBS_SIZE, OBS_SLICES


def _obs(pitch, hips):
  """An observation whose IMU leg (L1) is turned `pitch` about the axle, with the given hips."""
  obs = np.zeros(OBS_SIZE)
  obs[OBS_SLICES["base_pitch_sin"]] = np.sin(pitch)
  obs[OBS_SLICES["base_pitch_cos"]] = np.cos(pitch)
  dof = np.zeros(len(c.ACTUATED_JOINTS))
  dof[:3] = np.asarray(hips) / c.HIP_RANGE_RAD
  obs[OBS_SLICES["dof_pos"]] = dof
  return obs


def _slides_m(action):
  lo, hi = c.SLIDE_RANGE_M
  return (action[3:] * (hi - lo) + (lo + hi)) / 2


def test_compass_walk_mirrors_the_swing_pair_and_lifts_it():
  p = controllers.CompassWalkParams(sign=-1.0, step=0.2, lead=0.0, swing_gain=1.0, lift=0.005, push=0.012, push0=0.0)
  # Outer pair (L1, L4) at -0.1 rad (halfway to the swap, forward is -), inner pair (L2, L3) at +0.1.
  obs = _obs(-0.1, [0.2, 0.0, -0.2])
  a, stance_outer = controllers.compass_walk_action(np, obs, np.array(True), p)
  assert bool(stance_outer)  # -0.1 rad has not passed the 0.2 rad swap angle
  # The inner pair's target mirrors the stance pair: +0.1 rad, where it already is: hips unchanged.
  np.testing.assert_allclose(a[:3] * c.HIP_RANGE_RAD, [0.2, 0.0, -0.2], atol=1e-12)
  slides = _slides_m(a)
  # Stance frames (L1, L4) at push * (sign * angle / step) = 0.012 * 0.5; swing frames lifted.
  np.testing.assert_allclose(slides, [0.006, -0.005, -0.005, 0.006], atol=1e-12)


def test_compass_walk_swaps_pairs_past_the_step_angle():
  p = controllers.CompassWalkParams(step=0.2)
  obs = _obs(-0.25, [0.45, 0.0, -0.45])  # outer stance pair 0.25 rad past vertical, inner at +0.2
  a, stance_outer = controllers.compass_walk_action(np, obs, np.array(True), p)
  assert not bool(stance_outer)  # the inner pair now stands
  slides = _slides_m(a)
  assert slides[0] < 0 and slides[3] < 0  # the outer pair lifts its frames to swing
  # The outer pair swings to mirror the inner (stance) pair's +0.2 rad: to -0.2 rad.
  beta_in = -0.25 + 0.45
  phi = a[0] * c.HIP_RANGE_RAD  # new q1 = inner - outer target
  np.testing.assert_allclose(-0.25 + 0.45 - phi, -beta_in, atol=1e-12)


def test_compass_walk_does_not_swap_while_the_swing_pair_is_behind():
  # Both pairs leaning 0.3 rad forward-past-vertical: the old swap rule flipped the pairs every step.
  p = controllers.CompassWalkParams(step=0.2, ahead=0.5)
  obs = _obs(-0.3, [0.0, 0.0, 0.0])
  stance = np.array(True)
  for _ in range(3):
    _, stance = controllers.compass_walk_action(np, obs, stance, p)
    assert bool(stance)
