"""How many ground contacts touch at once under a policy: the share of control steps with each
count of touching contacts (distance < 0) among the contact slots MJX keeps
(`physics.max_contact_points`), over MJX episodes of an exported policy in its task's env.

A cap on the contact slots below the counts a gait reaches drops the shallowest contacts of
those steps; the table says how often that would happen.

  python3 benchmarks/contact_counts.py policies/roll.npz policies/walk.npz --episodes 32 --steps 500 --json contacts.json
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np

from tars3d_mjx import bench, evaluate, robustness, rundir
from tars3d_mjx.rollout import jit_with_policy, rollout


def touching_counts(policy_path: str, episodes: int, steps: int, seed: int = 0) -> tuple[np.ndarray, int]:
  """(touching contacts at the end of each control step while the episode is alive, a flat
  array; the contact slots MJX keeps)."""
  run = robustness.policy_file_run(policy_path)  # the file's task, in that task's default env
  env = rundir.env_from_run(run)
  policy = evaluate.exported_policy(policy_path, env)

  def record(state):
    data = getattr(state.pipeline_state, "_impl", state.pipeline_state)
    return (data.contact.dist < 0).sum(-1), state.done

  def run_episodes(pi, key):
    state = jax.vmap(env.reset)(jax.random.split(key, episodes))
    return rollout(env, pi, state, steps, record)[1]

  touching, done = jit_with_policy(run_episodes, policy)(jax.random.PRNGKey(seed))
  alive = np.cumsum(np.asarray(done), axis=0) == 0
  return np.asarray(touching)[alive], int(env.config.physics.max_contact_points)


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("policies", nargs="+")
  ap.add_argument("--episodes", type=int, default=32)
  ap.add_argument("--steps", type=int, default=500, help="control steps per episode")
  ap.add_argument("--json")
  args = ap.parse_args(argv)
  rows = []
  for path in args.policies:
    counts, slots = touching_counts(path, args.episodes, args.steps)
    share = np.bincount(counts, minlength=slots + 1) / counts.size
    rows.append(
      {
        "policy": path,
        "contact_slots": slots,
        "steps": int(counts.size),
        "mean_touching": float(counts.mean()),
        "max_touching": int(counts.max()),
        "share_by_count": [float(x) for x in share],
        "share_above_4": float((counts > 4).mean()),
      }
    )
  print("| policy | control steps | touching, mean | max | share > 4 | share with 0, 1, 2, ... |")
  print("| --- | ---: | ---: | ---: | ---: | --- |")
  for r in rows:
    shares = ", ".join(f"{x:.3f}" for x in r["share_by_count"])
    print(
      f"| {r['policy']} | {r['steps']} | {r['mean_touching']:.2f} | {r['max_touching']} | {r['share_above_4']:.3f} | {shares} |"
    )
  if args.json:
    bench.write_profile_json(args.json, "benchmarks/contact_counts.py", argv or sys.argv[1:], rows)
  return 0


if __name__ == "__main__":
  sys.exit(main())
