"""An exported policy evaluated in MJX on the flat scene's model with and without the plates'
terrain spheres (`model.load_model` leaves them out; `assets/scene_flat.xml` as written has them).

Each physics step agrees between the two models to float rounding, but a rolling robot's
trajectories are chaotic, so the same episode diverges: what must agree is the statistics over
many episodes. Both models run the same seeds and episodes. Prints a table and writes JSON.

  python3 benchmarks/flat_spheres_eval.py policies/roll_cpu.npz --task roll --episodes 128 --seeds 2 3 --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from env_variants_eval import pooled  # a sibling script: benchmarks/ leads sys.path when this runs

MODELS = ("without the spheres (the env's)", "the MJCF as written")


def evaluate_both(policy_path: str, task: str, episodes: int, seeds, seconds: float) -> list[dict]:
  import contextlib

  import tars3d_mjx
  from tars3d_mjx import evaluate
  from tars3d_mjx import model as robot_model

  rows = []
  for name, scene in zip(MODELS, (contextlib.nullcontext, robot_model.flat_scene_as_written)):
    with scene():
      env = tars3d_mjx.make_env(task)
    if env.config.scene != "flat":
      raise ValueError(f"--task {task}: its scene is {env.config.scene!r}; this compares the flat scene's models")
    policy = evaluate.exported_policy(policy_path, env)
    for seed in seeds:
      m = evaluate.rollout_metrics(env, policy, episodes, seconds, seed=seed)
      rows.append({"model": name, "ngeom": int(env.mj_model.ngeom), "seed": seed, "episodes": episodes, **m})
      print(
        f"{name} ({env.mj_model.ngeom} geoms), seed {seed}: {m['forward_speed_m_s']:.3f} m/s, "
        f"{m['fall_rate'] * episodes:.0f}/{episodes} fell",
        file=sys.stderr,
        flush=True,
      )
  return rows


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("policy", help="an exported policy (.npz)")
  p.add_argument("--task", default="roll")
  p.add_argument("--episodes", type=int, default=128)
  p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
  p.add_argument("--seconds", type=float, default=10.0)
  p.add_argument("--json")
  args = p.parse_args(argv)
  from tars3d_mjx import bench
  from tars3d_mjx.io import atomic_write_text

  rows = evaluate_both(args.policy, args.task, args.episodes, args.seeds, args.seconds)
  payload = {
    "card": bench.card(),
    "command": " ".join(["python3", "benchmarks/flat_spheres_eval.py"] + (argv or sys.argv[1:])),
    "date": time.strftime("%Y-%m-%d"),
    "policy": args.policy,
    "task": args.task,
    "rows": rows,
    "pooled": {name: pooled(rows, model=name) for name in MODELS},
  }
  if args.json:
    atomic_write_text(args.json, json.dumps(payload, indent=1, default=float) + "\n")
  for name, r in payload["pooled"].items():
    print(f"{name}: {r['forward_speed_m_s']:.3f} m/s over {r['episodes']} episodes, {r['falls']} fell")
  return 0


if __name__ == "__main__":
  sys.exit(main())
