"""Exported policies evaluated in MJX under env variants: each policy in its task's default env and
with config overrides on top (e.g. `physics.max_contact_points=4`), the same seeds and episodes in
every variant.

A variant that changes the physics of only some steps (a cap on the contact slots drops the
shallowest contacts of the steps that touch more) changes those episodes' trajectories, and a
rolling or walking robot's trajectories are chaotic, so the same episode diverges between
variants even where nothing that matters changed: what must agree is the statistics over many
episodes. `benchmarks/contact_counts.py` says how often a cap bites. Prints a table and writes JSON.

  python3 benchmarks/env_variants_eval.py policies/roll.npz policies/walk.npz \
      --variants "" physics.max_contact_points=4 --episodes 128 --seeds 0 1 --json out.json
"""

from __future__ import annotations

import argparse
import sys

NOMINAL = "(the task's default)"


def variant_name(overrides: str) -> str:
  return overrides or NOMINAL


def evaluate_policy(policy_path: str, variants, episodes: int, seeds, seconds: float) -> list[dict]:
  """Rows of (policy, variant, seed) for one exported policy under each variant's overrides
  ("" for its task's default env; "KEY=VALUE,KEY=VALUE" otherwise)."""
  from tars3d_mjx import evaluate, robustness, rundir
  from tars3d_mjx.config import parse_override_list

  run = robustness.policy_file_run(policy_path)  # the file's task, in that task's default env
  rows = []
  for overrides in variants:
    env = rundir.env_from_run(run, parse_override_list(overrides))
    policy = evaluate.exported_policy(policy_path, env)
    for seed in seeds:
      m = evaluate.rollout_metrics(env, policy, episodes, seconds, seed=seed)
      rows.append(
        {
          "policy": policy_path,
          "task": run["task"],
          "variant": variant_name(overrides),
          "seed": seed,
          "episodes": episodes,
          **m,
        }
      )
      print(
        f"{policy_path} {variant_name(overrides)}, seed {seed}: {m['forward_speed_m_s']:.3f} m/s, "
        f"{m['fall_rate'] * episodes:.0f}/{episodes} fell",
        file=sys.stderr,
        flush=True,
      )
  return rows


def pooled(rows: list[dict], **match) -> dict:
  """Episode-weighted mean speed and the falls over every row whose fields equal `match`."""
  mine = [r for r in rows if all(r[k] == v for k, v in match.items())]
  if not mine:
    raise ValueError(f"no rows with {match}; rows have {sorted({tuple(r[k] for k in match) for r in rows})}")
  n = sum(r["episodes"] for r in mine)
  return {
    "episodes": n,
    "forward_speed_m_s": sum(r["forward_speed_m_s"] * r["episodes"] for r in mine) / n,
    "falls": round(sum(r["fall_rate"] * r["episodes"] for r in mine)),
  }


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("policies", nargs="+", help="exported policies (.npz) of walk or roll")
  p.add_argument(
    "--variants",
    nargs="+",
    default=["", "physics.max_contact_points=4"],
    help='config overrides per variant, "KEY=VALUE,KEY=VALUE" ("" for the default env)',
  )
  p.add_argument("--episodes", type=int, default=128)
  p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
  p.add_argument("--seconds", type=float, default=10.0)
  p.add_argument("--json")
  args = p.parse_args(argv)
  from tars3d_mjx import bench

  rows = []
  for path in args.policies:
    rows += evaluate_policy(path, args.variants, args.episodes, args.seeds, args.seconds)
  summary = [
    {"policy": path, "variant": variant_name(v), **pooled(rows, policy=path, variant=variant_name(v))}
    for path in args.policies
    for v in args.variants
  ]
  if args.json:
    argv = argv if argv is not None else sys.argv[1:]
    bench.write_profile_json(
      args.json, "benchmarks/env_variants_eval.py", argv, rows, seconds=args.seconds, pooled=summary
    )
  for r in summary:
    print(
      f"{r['policy']} {r['variant']}: {r['forward_speed_m_s']:.3f} m/s over {r['episodes']} episodes, {r['falls']} fell"
    )
  return 0


if __name__ == "__main__":
  sys.exit(main())
