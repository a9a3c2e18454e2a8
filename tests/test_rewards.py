"""The reward terms against an independent numpy transcription of IsaacLab's compute_rewards."""

import numpy as np
import pytest

from tars3d_mjx import rewards


def isaaclab_compute_rewards(
  actions,
  reset_terminated,
  up_weight,
  heading_weight,
  heading_proj,
  up_proj,
  dof_vel,
  dof_pos_scaled,
  potentials,
  prev_potentials,
  actions_cost_scale,
  energy_cost_scale,
  dof_vel_scale,
  death_cost,
  alive_reward_scale,
  motor_effort_ratio,
):
  """Line by line from isaaclab_tasks/direct/locomotion/locomotion_env.py, torch -> numpy."""
  heading_weight_tensor = np.ones_like(heading_proj) * heading_weight
  heading_reward = np.where(heading_proj > 0.8, heading_weight_tensor, heading_weight * heading_proj / 0.8)
  up_reward = np.zeros_like(heading_reward)
  up_reward = np.where(up_proj > 0.93, up_reward + up_weight, up_reward)
  actions_cost = np.sum(actions**2, axis=-1)
  electricity_cost = np.sum(np.abs(actions * dof_vel * dof_vel_scale) * motor_effort_ratio[None], axis=-1)
  dof_at_limit_cost = np.sum(dof_pos_scaled > 0.98, axis=-1)
  alive_reward = np.ones_like(potentials) * alive_reward_scale
  progress_reward = potentials - prev_potentials
  total_reward = (
    progress_reward
    + alive_reward
    + up_reward
    + heading_reward
    - actions_cost_scale * actions_cost
    - energy_cost_scale * electricity_cost
    - dof_at_limit_cost
  )
  return np.where(reset_terminated, np.ones_like(total_reward) * death_cost, total_reward)


def test_matches_isaaclab_on_random_inputs():
  rng = np.random.default_rng(0)
  n = 512
  actions = rng.uniform(-1, 1, (n, 7)).astype(np.float32)
  dof_vel = rng.normal(0, 5, (n, 7)).astype(np.float32)
  dof_pos_scaled = rng.uniform(-1, 1, (n, 7)).astype(np.float32)
  heading_proj = rng.uniform(-1, 1, n).astype(np.float32)
  up_proj = rng.uniform(0.8, 1, n).astype(np.float32)  # straddles the 0.93 threshold
  distance = rng.uniform(990, 1000, n)
  dt = 0.01
  pot_prev = -distance / dt
  pot_now = -(distance - rng.uniform(-0.01, 0.01, n)) / dt
  terminated = rng.uniform(size=n) < 0.1
  w = dict(up=0.1, heading=0.5, actions=0.005, energy=0.05, alive=0.5, death=-2.0, dof_vel_scale=0.2)
  expected = isaaclab_compute_rewards(
    actions,
    terminated,
    w["up"],
    w["heading"],
    heading_proj,
    up_proj,
    dof_vel,
    dof_pos_scaled,
    pot_now,
    pot_prev,
    w["actions"],
    w["energy"],
    w["dof_vel_scale"],
    w["death"],
    w["alive"],
    np.ones(7, np.float32),
  )
  unscaled = rewards.terms(
    potential_now=pot_now.astype(np.float32),
    potential_prev=pot_prev.astype(np.float32),
    up_proj=up_proj,
    heading_proj=heading_proj,
    action=actions,
    dof_vel=dof_vel,
    dof_pos_scaled=dof_pos_scaled,
    axle_rate_rad_s=np.zeros(n, np.float32),
    dof_vel_scale=w["dof_vel_scale"],
    joint_soft_limit=0.95,
    spin_max_rad_s=10.0,
  )
  scales = {
    "progress": 1.0,
    "alive": w["alive"],
    "up": w["up"],
    "heading": w["heading"],
    "actions": -w["actions"],
    "energy": -w["energy"],
    "dof_at_limit": -1.0,
    "joint_limit": 0.0,
    "spin": 0.0,
    "traction": 0.0,
    "overspeed": 0.0,
  }
  total, scaled = rewards.combine(unscaled, scales, terminated, w["death"])
  # Potentials are ~1e5 in float32: the progress difference carries ~1e-2 rounding.
  np.testing.assert_allclose(np.asarray(total), expected, atol=2e-2)
  np.testing.assert_allclose(
    np.asarray(total) - np.asarray(scaled["progress"]) * ~terminated,
    expected - (pot_now - pot_prev) * ~terminated,
    atol=1e-4,
  )
  assert terminated.any() and (up_proj > 0.93).any() and (up_proj <= 0.93).any()


def test_paper_terms_by_hand():
  # joint_limit: |q| beyond 0.95 -> (0.99 - 0.95) + (0.97 - 0.95) = 0.06
  q = np.array([[0.99, -0.97, 0.5, 0, 0, 0, 0]], np.float32)
  assert abs(float(rewards._cost_joint_limit(q, 0.95)[0]) - 0.06) < 1e-6
  # dof_at_limit is one-sided in IsaacLab: 0.99 counts, -0.99 does not.
  assert float(rewards._cost_dof_at_limit(np.array([[0.99, -0.99, 0, 0, 0, 0, 0]]))[0]) == 1.0
  # spin: clipped forward wheel rate.
  np.testing.assert_allclose(rewards._reward_spin(np.array([3.0, 20.0, -20.0]), 10.0), [3, 10, -10])


def test_overspeed_costs_only_the_progress_past_the_cruise_speed():
  dt = 0.01
  speeds = np.array([-0.3, 0.1, 0.25, 0.6], np.float32)
  prev = np.full(4, -1000.0 / dt, np.float32)
  now = prev + speeds
  np.testing.assert_allclose(rewards._cost_overspeed(now, prev, 0.25), [0, 0, 0, 0.35], atol=1e-2)
  np.testing.assert_array_equal(rewards._cost_overspeed(now, prev), 0.0)  # no cruise speed: nothing past it
  per_env = np.array([0.25, 0.0, 0.05, 0.5], np.float32)  # a commanded speed per env (0: uncapped)
  np.testing.assert_allclose(rewards._cost_overspeed(now, prev, per_env), [0, 0, 0.2, 0.1], atol=1e-2)
  # At a scale of -1 the step past the cruise speed gives back what the progress term paid for it:
  # the same reward as the same shortfall below it.
  over = rewards._reward_progress(now, prev, 0.25) - rewards._cost_overspeed(now, prev, 0.25)
  np.testing.assert_allclose(over[3], 0.25 - (0.6 - 0.25), atol=1e-2)
  with pytest.raises(ValueError, match=r"reward.scales.overspeed = 1.0 would pay for the overspeed cost"):
    rewards.check_scales({"overspeed": 1.0})


def test_progress_target_speed_caps_only_above_it():
  dt = 0.01
  speeds = np.array([-0.3, 0.1, 0.25, 0.6], np.float32)
  prev = np.full(4, -1000.0 / dt, np.float32)
  now = prev + speeds  # potential = -distance / dt: a step's gain is the speed to target
  np.testing.assert_allclose(rewards._reward_progress(now, prev), speeds, atol=1e-2)  # 0: off, IsaacLab's
  np.testing.assert_allclose(rewards._reward_progress(now, prev, 0.25), [-0.3, 0.1, 0.25, 0.25], atol=1e-2)
