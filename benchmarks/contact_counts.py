"""How many ground contacts touch at once under a policy: the share of control steps with each
count of touching contacts (distance < 0) among the contact slots MJX keeps
(`physics.max_contact_points`), over MJX episodes of an exported policy in its task's env.

A cap on the contact slots below the counts a gait reaches drops the shallowest contacts of
those steps; the table says how often that would happen.

  python3 benchmarks/contact_counts.py policies/roll.npz policies/walk.npz --episodes 32 --steps 500 --json contacts.json
"""

from __future__ import annotations

import argparse
import datetime
import json

import jax
import numpy as np

from tars3d_mjx import evaluate, robustness, rundir
from tars3d_mjx.bench import card
from tars3d_mjx.io import atomic_write_text


def touching_counts(policy_path: str, episodes: int, steps: int, seed: int = 0) -> np.ndarray:
  """Touching contacts at the end of each control step while the episode is alive (a flat array)."""
  run = robustness.policy_file_run(policy_path)  # the file's task, in that task's default env
  env = rundir.env_from_run(run)
  policy = evaluate.exported_policy(policy_path, env)

  def rollout(key):
    state = jax.vmap(env.reset)(jax.random.split(key, episodes))

    def body(state, _):
      action = jax.vmap(lambda obs: policy.apply(policy.params, obs))(state.obs)
      state = jax.vmap(env.step)(state, action)
      data = getattr(state.pipeline_state, "_impl", state.pipeline_state)
      return state, ((data.contact.dist < 0).sum(-1), state.done)

    return jax.lax.scan(body, state, None, length=steps)[1]

  touching, done = jax.jit(rollout)(jax.random.PRNGKey(seed))
  alive = np.cumsum(np.asarray(done), axis=0) == 0
  return np.asarray(touching)[alive]


def main() -> None:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("policies", nargs="+")
  ap.add_argument("--episodes", type=int, default=32)
  ap.add_argument("--steps", type=int, default=500, help="control steps per episode")
  ap.add_argument("--json")
  args = ap.parse_args()
  rows = []
  for path in args.policies:
    counts = touching_counts(path, args.episodes, args.steps)
    share = np.bincount(counts, minlength=9) / counts.size
    rows.append(
      {
        "policy": path,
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
    out = {
      "card": card(),
      "date": datetime.date.today().isoformat(),
      "command": "python3 benchmarks/contact_counts.py "
      + " ".join(args.policies)
      + f" --episodes {args.episodes} --steps {args.steps}",
      "rows": rows,
    }
    atomic_write_text(args.json, json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
  main()
