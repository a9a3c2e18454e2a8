"""The scripted compass walk's logic, on numpy observations (no physics)."""

import numpy as np
import pytest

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


def _ext_m(action):
  """The bottom soles' extension of each leg (m): minus the slide (a positive slide shortens
  the bottom spoke)."""
  return -_slides_m(action)


def _walk_obs(p_out, p_in):
  """Outer pair's foot `p_out` and inner pair's `p_in` ahead of the axle (rad)."""
  return _obs(-p_out, [p_out - p_in, 0.0, p_in - p_out])  # leg angle = -foot angle


def _walking(stance_outer, now, v=0.0):
  """Memory of a walk whose stance foot is at `now` rolling forward at v (m/s): the last step's
  angle is where it was dt ago (the rocker's speed is -R x the stance foot's rate)."""
  last = now + v * c.CONTROL_DT_S / c.ARC_RADIUS_M
  return controllers.CompassWalkMemory(np.array(stance_outer), np.array(True), np.array(last), np.array(0.0))


def test_a_positive_slide_shortens_the_bottom_spoke():
  # The convention the compass walk's slides rest on, read off the model itself.
  import mujoco

  from tars3d_mjx import model as robot_model

  m = robot_model.load_model("flat")
  foot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "foot_1_bottom")
  slide = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "slide_1")]
  z = []
  for q in (0.0, 0.01):
    d = mujoco.MjData(m)
    d.qpos[slide] = q
    mujoco.mj_forward(m, d)
    z.append(d.geom_xpos[foot][2])
  assert z[1] - z[0] == pytest.approx(0.01, abs=1e-9)  # the bottom sole rises: shorter spoke


def test_compass_walk_mid_stance_lifts_the_swing_and_pumps_the_stance():
  p = controllers.CompassWalkParams()
  span = p.swap_angle - p.together
  p_st = -0.5 * span  # the outer stance foot half-way behind: s = -0.5
  f = -(2 * p.swap_angle + p.together) * -0.5 + p.swap_angle * (-0.5) ** 3  # the cubic's swing target
  obs = _walk_obs(p_st, f)
  a, mem = controllers.compass_walk_action(np, obs, _walking(True, p_st), p)
  assert bool(mem.stance_outer) and bool(mem.walking)
  np.testing.assert_allclose(a[:3] * c.HIP_RANGE_RAD, [p_st - f, 0.0, f - p_st], atol=1e-12)  # at rest: already there
  # At rest the pump is fully on: stance soles extended by extend + push * 0.5; swing soles up.
  np.testing.assert_allclose(
    _ext_m(a), [p.extend + 0.5 * p.push, -p.lift, -p.lift, p.extend + 0.5 * p.push], atol=1e-12
  )
  # At the set speed the pump is off; above it the soles extend only while the foot is ahead.
  # (The speed is the rocker's, from the stance foot's rate; the hips lead it by lag_s.)
  a, _ = controllers.compass_walk_action(np, _walk_obs(p_st, f), _walking(True, p_st, v=p.speed), p)
  np.testing.assert_allclose(_ext_m(a)[[0, 3]], p.extend, atol=1e-12)
  a, _ = controllers.compass_walk_action(np, _walk_obs(-p_st, -f), _walking(True, -p_st, v=p.speed + p.band), p)
  s_led = (-p_st - (p.speed + p.band) / c.ARC_RADIUS_M * p.lag_s) / span
  np.testing.assert_allclose(_ext_m(a)[[0, 3]], p.extend + s_led * p.push, atol=1e-12)


def test_compass_walk_hip_targets_are_continuous_through_a_swap():
  p = controllers.CompassWalkParams()
  eps = 1e-4
  # Just before the swap: outer stance foot at -swap + eps, inner swing foot at +swap - eps.
  before, mem = controllers.compass_walk_action(
    np, _walk_obs(-p.swap_angle + eps, p.swap_angle - eps), _walking(True, -p.swap_angle + eps), p
  )
  assert bool(mem.stance_outer)
  after, mem = controllers.compass_walk_action(
    np, _walk_obs(-p.swap_angle - eps, p.swap_angle + eps), _walking(True, -p.swap_angle - eps), p
  )
  assert not bool(mem.stance_outer)  # swapped: the inner pair stands
  np.testing.assert_allclose(after[:3], before[:3], atol=1e-3)  # the hips do not jump
  # ... and past the scissor the split is held at 2 swap_angle: the pairs turn as one.
  np.testing.assert_allclose(after[0] * c.HIP_RANGE_RAD, -2 * p.swap_angle, atol=1e-12)


def test_compass_walk_swaps_only_with_the_swing_pair_ahead():
  p = controllers.CompassWalkParams()
  # Both pairs behind (the old rule's chatter): no swap.
  _, mem = controllers.compass_walk_action(np, _walk_obs(-0.4, -0.35), _walking(True, -0.4), p)
  assert bool(mem.stance_outer)
  # Stance behind the swap angle, swing planted ahead: swap.
  _, mem = controllers.compass_walk_action(np, _walk_obs(-0.34, 0.2), _walking(True, -0.34), p)
  assert not bool(mem.stance_outer)


def test_compass_walk_start_splits_the_pairs_then_extends_the_rear_pair():
  p = controllers.CompassWalkParams()
  split = p.swap_angle - p.together / 2
  mem = controllers.compass_walk_memory(np)
  for k in range(1, int(round(p.split_s / c.CONTROL_DT_S)) + 3):
    a, mem = controllers.compass_walk_action(np, _walk_obs(0.0, 0.0), mem, p)
    assert not bool(mem.walking) and not bool(mem.stance_outer)
    opened = min(k * c.CONTROL_DT_S / p.split_s, 1.0)  # the split opens over split_s, outer pair ahead
    np.testing.assert_allclose(a[:3] * c.HIP_RANGE_RAD, [2 * split * opened, 0.0, -2 * split * opened], atol=1e-9)
    np.testing.assert_allclose(_ext_m(a), p.extend, atol=1e-12)
  # Split evenly: the rear (inner) pair pushes, the front one stays.
  a, mem = controllers.compass_walk_action(np, _walk_obs(split, -split), mem, p)
  np.testing.assert_allclose(_ext_m(a), [p.extend, p.extend + p.push, p.extend + p.push, p.extend], atol=1e-12)
  # Split unevenly (the front pair too far ahead): the front pair is loaded, the rear unloaded.
  a, _ = controllers.compass_walk_action(np, _walk_obs(split + 0.03, -split + 0.03), mem, p)
  assert _ext_m(a)[0] > p.extend > _ext_m(a)[1]
  # The walk begins with the first swap.
  _, mem = controllers.compass_walk_action(np, _walk_obs(p.swap_angle - p.together, -p.swap_angle - 0.01), mem, p)
  assert bool(mem.walking) and bool(mem.stance_outer)
