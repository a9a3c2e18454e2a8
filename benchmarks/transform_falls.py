"""Where a transform policy's unfold fails: the falls in the walk after the first roll of the
evaluation schedule (walk 5 s, roll 5 s, walk 5 s, roll 5 s), against the roll's state at the
roll -> walk command.

Deterministic episodes of a policy file in MJX on the nominal robot. For each episode still up at
the command: its forward speed and the IMU leg's angle within one 45 deg spoke of the wheel at the
command, and whether it falls before the walk phase ends. The falls are then split by quartile of
that speed and by quarter of the spoke: if the unfold failed at a bad moment of the wheel's turn,
the falls would gather in one quarter of the spoke; if it failed after a poor roll, in the slow
quartile.

Usage: python benchmarks/transform_falls.py [--policy policies/transform.npz] [--episodes 128]
       [--seed 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import shlex
import sys

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

SPOKE_RAD = 2 * np.pi / 8  # an 8-spoke rimless wheel: the pose repeats every 45 deg of turn


def unfold_falls(speed, pitch, done, command_step: int, end_step: int) -> dict:
  """The falls between `command_step` and `end_step` of episodes alive before `command_step`,
  split by quartile of the forward speed and by quarter of the spoke angle at the step before it.
  speed, pitch (rad), done: [steps, episodes] after each step (numpy)."""
  speed, pitch, done = map(np.asarray, (speed, pitch, done))
  alive = np.cumprod(1 - done, axis=0) > 0  # alive after each step
  at = command_step - 1
  up = alive[at]
  fell = up & ~alive[end_step - 1]
  v, angle = speed[at][up], np.mod(pitch[at][up], SPOKE_RAD)
  f = fell[up]
  edges = np.quantile(v, [0, 0.25, 0.5, 0.75, 1]) if v.size else np.zeros(5)
  by_speed = []
  for i in range(4):
    inside = (v >= edges[i]) & ((v < edges[i + 1]) if i < 3 else (v <= edges[i + 1]))
    by_speed.append(
      {
        "from_m_s": float(edges[i]),
        "to_m_s": float(edges[i + 1]),
        "episodes": int(inside.sum()),
        "fell": int(f[inside].sum()),
      }
    )
  quarter = np.minimum((angle / (SPOKE_RAD / 4)).astype(int), 3)
  by_spoke = [
    {
      "from_deg": 11.25 * i,
      "to_deg": 11.25 * (i + 1),
      "episodes": int((quarter == i).sum()),
      "fell": int(f[quarter == i].sum()),
    }
    for i in range(4)
  ]
  return {
    "episodes": int(done.shape[1]),
    "up_at_command": int(up.sum()),
    "fell_in_walk": int(fell.sum()),
    "fell_by_walk_end": int((~alive[end_step - 1]).sum()),
    "by_speed": by_speed,
    "by_spoke": by_spoke,
  }


def tables(r: dict) -> str:
  """The falls of `unfold_falls`'s result as two markdown tables: by speed, by spoke angle."""

  def share(b):
    return f"{b['fell'] / max(b['episodes'], 1):.0%}"

  lines = ["| forward speed at the command | episodes | fell |", "| --- | ---: | ---: |"]
  lines += [f"| {b['from_m_s']:.2f} to {b['to_m_s']:.2f} m/s | {b['episodes']} | {share(b)} |" for b in r["by_speed"]]
  lines += ["", "| angle within the 45 deg spoke | episodes | fell |", "| --- | ---: | ---: |"]
  lines += [f"| {b['from_deg']:g} to {b['to_deg']:g} deg | {b['episodes']} | {share(b)} |" for b in r["by_spoke"]]
  return "\n".join(lines)


def measure(policy_path: str, episodes: int, seed: int) -> dict:
  import jax

  from tars3d_mjx import evaluate as ev
  from tars3d_mjx import modes
  from tars3d_mjx.envs import make_env
  from tars3d_mjx.rollout import jit_with_policy, rollout

  env = make_env("transform", {"command.schedule": ev.TRANSFORM_SCHEDULE, "randomize.enabled": False})
  policy = ev.exported_policy(policy_path, env)
  schedule = modes.parse_schedule(ev.TRANSFORM_SCHEDULE)
  ends = np.cumsum([s for _, s in schedule])
  k = next(i for i in range(1, len(schedule)) if schedule[i - 1][0] == "roll" and schedule[i][0] == "walk")
  command_step, end_step = int(round(ends[k - 1] / env.dt)), int(round(ends[k] / env.dt))

  def record(s):
    kin = jax.vmap(env.kinematics)(s.pipeline_state)
    return kin.lin_vel_b[:, 0], kin.pitch, s.done

  def run(pi, rng):
    state = jax.vmap(env.reset)(jax.random.split(rng, episodes))
    return rollout(env, pi, state, end_step, record)[1]

  speed, pitch, done = (np.asarray(x) for x in jit_with_policy(run, policy)(jax.random.PRNGKey(seed)))
  out = unfold_falls(speed, pitch, done, command_step, end_step)
  out["command_s"], out["walk_ends_s"] = float(ends[k - 1]), float(ends[k])
  return out


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--policy", default="policies/transform.npz")
  parser.add_argument("--episodes", type=int, default=128)
  parser.add_argument("--seed", type=int, default=1)
  parser.add_argument("--json")
  args = parser.parse_args(argv)
  if args.episodes < 4:
    parser.error(f"--episodes {args.episodes}: at least 4 (one per quartile)")
  r = measure(args.policy, args.episodes, args.seed)
  print(
    f"{args.policy}: {r['fell_in_walk']} of {r['up_at_command']} episodes up at the roll -> walk command "
    f"({r['command_s']:g} s) fall before {r['walk_ends_s']:g} s ({r['fell_by_walk_end']} of {r['episodes']} down by then)"
  )
  print(tables(r))
  if args.json:
    from tars3d_mjx.bench import card
    from tars3d_mjx.io import atomic_write_text

    payload = dict(
      r,
      card=card(),
      policy=args.policy,
      seed=args.seed,
      date=datetime.date.today().isoformat(),
      command="python benchmarks/transform_falls.py " + shlex.join(argv if argv is not None else sys.argv[1:]),
    )
    atomic_write_text(args.json, json.dumps(payload, indent=1) + "\n")


if __name__ == "__main__":
  main()
