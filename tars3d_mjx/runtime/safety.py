"""The safety layer: a pure function between the policy and the servos.

Whatever arrives (NaN, inf, huge values, a non-finite last target), the returned targets are
finite, inside the joint limits, and within one control period's rate limit of the last safe
targets. The limits themselves must be finite and ordered: they come from the robot
(`spec.robot_limits`), checked once, never from what the policy outputs.
"""

from __future__ import annotations

import numpy as np


def check_limits(low, high, max_step) -> None:
  low, high, max_step = (np.asarray(a, np.float64) for a in (low, high, max_step))
  if not (low.shape == high.shape == max_step.shape):
    raise ValueError(f"limit shapes differ: low {low.shape}, high {high.shape}, max_step {max_step.shape}")
  if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(np.isfinite(max_step))):
    raise ValueError("safety limits must be finite")
  if np.any(high < low) or np.any(max_step <= 0):
    raise ValueError("safety limits need low <= high and a positive max_step")


def safe_targets(desired, last_safe, low, high, max_step):
  """(targets [7], held: bool). Non-finite desired targets hold the last safe ones.

  A non-finite entry of `last_safe` (it should never be one) is taken as the middle of its
  range, and the result is then a hold there (held=True): no rate limit can start from it."""
  check_limits(low, high, max_step)
  low, high, max_step = (np.asarray(a, np.float64) for a in (low, high, max_step))
  last = np.asarray(last_safe, np.float64)
  desired = np.asarray(desired, np.float64)
  if last.shape != low.shape:
    return np.clip(0.5 * (low + high), low, high), True
  if not np.all(np.isfinite(last)):
    return np.clip(np.where(np.isfinite(last), last, 0.5 * (low + high)), low, high), True
  last = np.clip(last, low, high)
  if desired.shape != last.shape or not np.all(np.isfinite(desired)):
    return last, True
  step = np.clip(np.clip(desired, low, high) - last, -max_step, max_step)
  return np.clip(last + step, low, high), False
