"""Reward terms: IsaacLab `LocomotionEnv.compute_rewards`, one small pure function a term.

Each term is unscaled; `combine` multiplies by the config's signed scales (costs negative) and
sums. With scales progress=1, alive=a, up=u, heading=h, actions=-k_a, energy=-k_e,
dof_at_limit=-1 the sum equals IsaacLab's `total_reward`, and `death_cost` replaces it on a
terminating step. The paper's additions are `joint_limit` and `spin` (rolling).
"""

from __future__ import annotations

from typing import Mapping

import jax.numpy as jnp

from tars3d_mjx import modes

UP_THRESHOLD = 0.93  # IsaacLab: up bonus when up_proj > 0.93
HEADING_THRESHOLD = 0.8  # IsaacLab: full heading bonus when heading_proj > 0.8
DOF_LIMIT_THRESHOLD = 0.98  # IsaacLab: a scaled joint position above this is "at its limit"


PROGRESS_DT = ("physics", "control")  # what the potential is divided by (reward.progress_dt)


def potential(distance_to_target_m, dt_s):
  """IsaacLab's potential: -distance / dt.

  IsaacLab's `LocomotionEnv` divides by `cfg.sim.dt`, the physics step, while a reward is paid
  once a control step: a step's potential gain is then (decimation x speed to target). Dividing
  by the control period instead gives the speed itself (reward.progress_dt = "control").
  """
  return -distance_to_target_m / dt_s


def _reward_progress(potential_now, potential_prev, cap=0.0):
  """The potential's gain over a control step (IsaacLab). With `cap` > 0, counted only up to
  `cap` (the env turns reward.target_speed_m_s into these units): the paper trained its walks at
  low target speeds, and a walker paid for every extra m/s trades its footing for speed."""
  progress = potential_now - potential_prev
  if isinstance(cap, (int, float)):
    return jnp.minimum(progress, cap) if cap > 0 else progress
  return jnp.where(cap > 0, jnp.minimum(progress, cap), progress)  # a per-env cap (a commanded speed)


def _cost_overspeed(potential_now, potential_prev, cap=0.0):
  """How far the potential's gain over a control step passes `cap` (the progress that
  `_reward_progress` leaves unpaid), 0 without a cap. Scaled by reward.scales.overspeed (<= 0):
  at -1 a step past the cruise speed costs what the same shortfall below it does, so the gait is
  asked to hold the cruise speed rather than to pass it where the floor allows."""
  return potential_now - potential_prev - _reward_progress(potential_now, potential_prev, cap)


def _reward_alive(like):
  return jnp.ones_like(like)


def _reward_up(up_proj):
  return jnp.where(up_proj > UP_THRESHOLD, 1.0, 0.0)


def _reward_heading(heading_proj):
  return jnp.where(heading_proj > HEADING_THRESHOLD, 1.0, heading_proj / HEADING_THRESHOLD)


def _cost_actions(action):
  return jnp.sum(action**2, axis=-1)


def _cost_energy(action, dof_vel, dof_vel_scale, motor_effort_ratio=1.0):
  return jnp.sum(jnp.abs(action * dof_vel * dof_vel_scale) * motor_effort_ratio, axis=-1)


def _cost_dof_at_limit(dof_pos_scaled):
  # One-sided, as in IsaacLab: only the upper end counts.
  return jnp.sum(dof_pos_scaled > DOF_LIMIT_THRESHOLD, axis=-1).astype(jnp.float32)


def _cost_joint_limit(dof_pos_scaled, soft_limit):
  """The paper's joint-limit penalty: how far, in scaled units, joints pass a soft limit."""
  return jnp.sum(jnp.maximum(jnp.abs(dof_pos_scaled) - soft_limit, 0.0), axis=-1)


def traction_excess(normal, tangential, margin):
  """The tangential contact force beyond `margin` x the normal force, summed over contacts
  ([..., contacts] -> [...]): the traction a gait asks of the floor past what a floor of
  friction `margin` could give. 0 for a gait that stays inside that smaller cone."""
  return jnp.sum(jnp.maximum(tangential - margin * normal, 0.0), axis=-1)


def _reward_spin(axle_rate_rad_s, max_rate_rad_s):
  """The paper's angular-velocity reward for rolling: forward wheel rate about the axle."""
  return jnp.clip(axle_rate_rad_s, -max_rate_rad_s, max_rate_rad_s)


def _reward_mode(performed, commanded):
  """The transform task's mode reward: 1 while the pose performs the commanded mode
  (modes.performed), 0 in between or in the other mode: nothing for lingering mid-fold."""
  return jnp.where(performed == commanded, 1.0, 0.0)


def _cost_wrong_mode(performed, commanded):
  """The transform task's cost of staying in the other mode: 1 while the pose performs the mode
  that is not commanded (a wheel under a walk command, a walker under a roll command), 0 in the
  commanded mode or mid-fold. Without it, staying a wheel under a walk command is a safe way to
  collect the alive reward."""
  return jnp.where((performed != commanded) & (performed != modes.BETWEEN), 1.0, 0.0)


def _reward_transition(reached, reached_before):
  """The transform task's one-off bonus: 1 on the step a commanded mode is first reached after
  the command changed (`reached_before`: it had been reached since the change), else 0."""
  return jnp.where(reached & ~reached_before, 1.0, 0.0)


def _reward_fold(min_fold, commanded):
  """The transform task's shaping toward the commanded pose, in [0, 1]: how far the fold has gone
  to the commanded mode's threshold, read from the less folded outer hip (`min_fold`: its
  |angle| / 90 deg, the first of modes.fold). Roll: its share of ROLL_FOLD; walk: how far it has
  come down from 90 deg to WALK_FOLD. 1 once the pose performs the commanded mode, so it pays
  nothing beyond it."""
  to_roll = jnp.clip(min_fold / modes.ROLL_FOLD, 0.0, 1.0)
  to_walk = jnp.clip((1.0 - min_fold) / (1.0 - modes.WALK_FOLD), 0.0, 1.0)
  return jnp.where(commanded == modes.ROLL, to_roll, to_walk)


def mode_terms(*, performed, commanded, reached_before, hips) -> dict:
  """The transform task's terms beside `terms`, each [...]: `mode`, `wrong_mode`, `transition` and `fold`
  (`hips`: [..., 3] hip angles, rad)."""
  reached = performed == commanded
  return {
    "mode": _reward_mode(performed, commanded),
    "wrong_mode": _cost_wrong_mode(performed, commanded),
    "transition": _reward_transition(reached, reached_before),
    "fold": _reward_fold(modes.fold(jnp, hips)[0], commanded),
  }


MODE_TERM_NAMES = ("mode", "wrong_mode", "transition", "fold")


def terms(
  *,
  potential_now,
  potential_prev,
  up_proj,
  heading_proj,
  action,
  dof_vel,
  dof_pos_scaled,
  axle_rate_rad_s,
  dof_vel_scale,
  joint_soft_limit,
  spin_max_rad_s,
  progress_cap=0.0,
  traction=0.0,
) -> dict:
  """All unscaled terms, each [...]; `traction` is the env's `traction_excess` in body weights
  (0 where reward.scales.traction is 0: the env then does not compute it)."""
  return {
    "progress": _reward_progress(potential_now, potential_prev, progress_cap),
    "alive": _reward_alive(up_proj),
    "up": _reward_up(up_proj),
    "heading": _reward_heading(heading_proj),
    "actions": _cost_actions(action),
    "energy": _cost_energy(action, dof_vel, dof_vel_scale),
    "dof_at_limit": _cost_dof_at_limit(dof_pos_scaled),
    "joint_limit": _cost_joint_limit(dof_pos_scaled, joint_soft_limit),
    "spin": _reward_spin(axle_rate_rad_s, spin_max_rad_s),
    "traction": jnp.zeros_like(up_proj) + traction,
    "overspeed": _cost_overspeed(potential_now, potential_prev, progress_cap),
  }


TERM_NAMES = (
  "progress",
  "alive",
  "up",
  "heading",
  "actions",
  "energy",
  "dof_at_limit",
  "joint_limit",
  "spin",
  "traction",
  "overspeed",
)
# Scales <= 0: a positive one would pay for the cost (wrong_mode: the transform task's own).
COST_TERMS = ("actions", "energy", "dof_at_limit", "joint_limit", "traction", "overspeed", "wrong_mode")


def check_scales(scales: Mapping) -> None:
  """A cost term's scale must be <= 0 (ValueError naming it otherwise)."""
  for name in COST_TERMS:
    if name in scales and scales[name] > 0:
      raise ValueError(
        f"reward.scales.{name} = {scales[name]} would pay for the {name} cost: cost scales are <= 0 "
        f"(the default is negative; e.g. reward.scales.{name}=-{scales[name]}). Cost terms: {', '.join(COST_TERMS)}"
      )


def combine(unscaled: Mapping, scales: Mapping, terminated, death_cost: float):
  """(total [...], scaled terms): the scaled sum of the terms in `unscaled` (those of `terms`, and
  a task's own such as `mode_terms`), replaced by death_cost where terminated."""
  # float32 and not weak-typed, as reset's zeros are: a term from python constants alone (`up`
  # is jnp.where(.., 1.0, 0.0)) would otherwise make the state step returns differ in type from
  # the one reset returns, and a jitted step compile a second time.
  scaled = {name: (unscaled[name] * scales[name]).astype(jnp.float32) for name in unscaled}
  total = sum(scaled.values())
  return jnp.where(terminated, death_cost, total), scaled
