"""The safety layer: a pure function between the policy and the servos.

Whatever arrives (NaN, inf, huge values), the returned targets are finite, inside the joint
limits, and within one control period's rate limit of the last safe targets.
"""

from __future__ import annotations

import numpy as np


def safe_targets(desired, last_safe, low, high, max_step):
  """(targets [7], held: bool). Non-finite desired targets hold the last safe ones."""
  desired = np.asarray(desired, np.float64)
  last = np.clip(np.asarray(last_safe, np.float64), low, high)
  if desired.shape != last.shape or not np.all(np.isfinite(desired)):
    return last, True
  step = np.clip(np.clip(desired, low, high) - last, -max_step, max_step)
  return np.clip(last + step, low, high), False
