"""Walk and roll as modes of one policy: the mode command, the mode a pose performs, schedules.

Shared by the `transform` env (jax.numpy), the gait classifier and the robot runtime (numpy),
and free of jax, as the runtime needs.

The mode a pose performs is read from the outer hips alone, which is what the fold changes: with
both outer hips near 90 deg each side of the robot is an 8-spoke rimless wheel (the roll pose,
`constants.ROLL_HIPS_RAD`); with both near 0 the legs stand as the compass walker's two pairs.
`fold` (each outer hip's |angle| / 90 deg) measures how far the fold has gone; the less folded
hip decides the mode.
"""

from __future__ import annotations

import math

MODES = ("walk", "roll")  # command index: walk 0, roll 1
WALK, ROLL, BETWEEN = 0, 1, -1  # performed-mode labels; BETWEEN: in the middle of a fold
# The observation's command fields, after observation.OBS_LAYOUT.
COMMAND_LAYOUT = (
  ("command_roll", 1),  # +1: roll, -1: walk
  ("command_speed", 1),  # the commanded forward speed of that mode (m/s)
)
COMMAND_SIZE = sum(size for _, size in COMMAND_LAYOUT)
# A pose rolls when both outer hips are folded past ROLL_FOLD (72 deg): each side is a wheel. It
# walks when the less folded one is below WALK_FOLD (54 deg): that side's legs stand apart as
# the walker's, whatever the other side does. The learned walk (policies/walk.npz) holds its
# left hip near 125 deg, the inner leg L2 hovering, and swings the right one between 30 and
# 50 deg; the less folded hip stays below 54 deg 97 % of the time.
ROLL_FOLD = 0.8
WALK_FOLD = 0.6
OUTER_HIPS = (0, 2)  # indices of the outer hips among the hips / actuated joints


def fold(xp, hips):
  """[...] each outer hip's |angle| / 90 deg, the smaller for roll and the larger for walk:
  (min_fold, max_fold) from hip angles [..., >= 3] (rad)."""
  a = xp.abs(hips[..., OUTER_HIPS[0]]) / (math.pi / 2)
  b = xp.abs(hips[..., OUTER_HIPS[1]]) / (math.pi / 2)
  return xp.minimum(a, b), xp.maximum(a, b)


def performed(xp, hips):
  """[...] the mode the pose performs: ROLL (both outer hips folded past ROLL_FOLD), WALK (the less
  folded one below WALK_FOLD) or BETWEEN."""
  low, _ = fold(xp, hips)
  return xp.where(low >= ROLL_FOLD, ROLL, xp.where(low <= WALK_FOLD, WALK, BETWEEN))


def command_vector(xp, mode, speed_m_s):
  """[..., COMMAND_SIZE] the observation's command fields from the mode index (0 walk, 1 roll)
  and its speed."""
  sign = xp.where(xp.asarray(mode) == ROLL, 1.0, -1.0)
  return xp.stack([sign, xp.asarray(speed_m_s, dtype=sign.dtype) * xp.ones_like(sign)], axis=-1)


def parse_schedule(text: str) -> tuple[tuple[str, float], ...]:
  """'walk:5,roll:5,walk:5' -> (('walk', 5.0), ('roll', 5.0), ('walk', 5.0)); ValueError naming
  the bad part otherwise."""
  if not text or not text.strip():
    raise ValueError("empty mode schedule; e.g. walk:5,roll:5,walk:5 (mode:seconds, modes: walk, roll)")
  out = []
  for part in text.split(","):
    mode, sep, seconds = part.strip().partition(":")
    if mode not in MODES:
      raise ValueError(f"mode schedule {text!r}: unknown mode {mode!r} in {part.strip()!r}; valid: {', '.join(MODES)}")
    try:
      value = float(seconds) if sep else float("nan")
    except ValueError:
      value = float("nan")
    if not (math.isfinite(value) and value > 0):
      raise ValueError(f"mode schedule {text!r}: {part.strip()!r} needs a positive duration in seconds (e.g. {mode}:5)")
    out.append((mode, value))
  return tuple(out)


def schedule_at(schedule, t_s: float) -> int:
  """The commanded mode index at time t_s of a parsed schedule (its last mode after its end)."""
  end = 0.0
  for mode, seconds in schedule:
    end += seconds
    if t_s < end:
      return MODES.index(mode)
  return MODES.index(schedule[-1][0])


def transitions(commanded, performed_modes, dt: float, settle_steps: int = 10) -> list[dict]:
  """The transitions of one rollout, from the commanded mode [T] (0/1) and the performed mode [T]
  (WALK, ROLL, BETWEEN): one record per command change, with its direction ("walk->roll"), the
  step it was commanded, and `time_s`, the time until the performed mode equalled the command
  for `settle_steps` steps in a row (None if it never did before the next change or the end)."""
  import numpy as np

  commanded, performed_modes = np.asarray(commanded), np.asarray(performed_modes)
  changes = [i for i in range(1, len(commanded)) if commanded[i] != commanded[i - 1]]
  out = []
  for n, start in enumerate(changes):
    end = changes[n + 1] if n + 1 < len(changes) else len(commanded)
    target = commanded[start]
    match = performed_modes[start:end] == target
    time_s = None
    run = 0
    for k, ok in enumerate(match):
      run = run + 1 if ok else 0
      if run >= settle_steps:
        time_s = (k - settle_steps + 1) * dt
        break
    out.append({"direction": f"{MODES[commanded[start - 1]]}->{MODES[target]}", "step": start, "time_s": time_s})
  return out
