"""Actions in [-1, 1] to joint targets: shared by the MJX envs (jnp) and the runtime (numpy)."""

from __future__ import annotations


def action_to_target(xp, action, prev_target, ctrl_low, ctrl_high, locked_mask, locked_value, max_step):
  """Targets [..., 7]: actions mapped onto the ranges, locked hips held, then rate-limited
  from `prev_target` by `max_step` (servo speed x control period)."""
  action = xp.clip(action, -1.0, 1.0)
  desired = ctrl_low + (action + 1.0) * 0.5 * (ctrl_high - ctrl_low)
  desired = xp.where(locked_mask, locked_value, desired)
  return prev_target + xp.clip(desired - prev_target, -max_step, max_step)
