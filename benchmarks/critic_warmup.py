"""A trained policy fine-tuned from its exported file, with and without the critic warm-up: the
evaluation speed and episode length at each of Brax's evaluations (`tars3d train --init-from
POLICY.npz`, `critic_warmup_steps` as configured against 0).

Each variant and seed is one `tars3d train` run under `--out`; runs already complete are read,
not trained again. The table and the JSON give, per evaluation, the mean forward speed per alive
step and the mean episode length of Brax's deterministic evaluation (an episode shorter than the
limit fell).

Usage: python benchmarks/critic_warmup.py [--task walk] [--policy policies/walk.npz]
       [--timesteps 768000] [--evals 3] [--seeds 0] [--out runs/critic_warmup] [--json out.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import shlex
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

VARIANTS = {"warm-up": {}, "none": {"critic_warmup_steps": 0}}


def eval_rows(run_dir: pathlib.Path) -> list[dict]:
  """(step, speed, episode length) of each evaluation in a run's metrics.jsonl."""
  from tars3d_mjx import training

  rows = []
  for line in (run_dir / "metrics.jsonl").read_text().splitlines():
    record = json.loads(line) if line.strip() else {}
    if "eval/episode_forward_speed" in record:
      rows.append(
        {
          "step": int(record["step"]),
          "speed_m_s": training.mean_eval_speed(record),
          "episode_length": float(record["eval/avg_episode_length"]),
        }
      )
  return rows


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--task", default="walk")
  parser.add_argument("--policy", default="policies/walk.npz")
  parser.add_argument("--timesteps", type=int, default=768_000)
  parser.add_argument("--evals", type=int, default=3, help="Brax evaluations, the one before training included")
  parser.add_argument("--seeds", type=int, nargs="+", default=[0])
  parser.add_argument("--size", default="small")
  parser.add_argument("--out", default="runs/critic_warmup")
  parser.add_argument("--json")
  args = parser.parse_args(argv)
  if not pathlib.Path(args.policy).is_file():
    raise SystemExit(f"--policy {args.policy}: no such file (an exported policy, e.g. policies/walk.npz)")

  from tars3d_mjx import rundir, training

  results = []
  for seed in args.seeds:
    for name, ppo in VARIANTS.items():
      run_dir = pathlib.Path(args.out) / f"{args.task}_{name}_s{seed}"
      ppo = dict(ppo, num_evals=args.evals)
      done = rundir.checkpoint_steps(run_dir)
      if not done or done[-1] < args.timesteps * 0.99:
        print(f"[critic_warmup] training {run_dir} ({name}, seed {seed}) ...", file=sys.stderr, flush=True)
        training.train(
          args.task,
          run_dir,
          ppo_overrides=None if done else dict(ppo, num_timesteps=args.timesteps, seed=seed),
          size=args.size,
          resume=bool(done),
          init_from=None if done else args.policy,
        )
      results.append({"variant": name, "seed": seed, "run": str(run_dir), "evals": eval_rows(run_dir)})

  steps = sorted({e["step"] for r in results for e in r["evals"]})
  header = "| variant | seed | " + " | ".join(f"{s:,} steps" for s in steps) + " |"
  print(header + "\n| --- | ---: |" + " ---: |" * len(steps))
  for r in results:
    cells = {e["step"]: f"{e['speed_m_s']:.3f} m/s, {e['episode_length']:.0f} long" for e in r["evals"]}
    print(f"| {r['variant']} | {r['seed']} | " + " | ".join(cells.get(s, "-") for s in steps) + " |")
  if args.json:
    from tars3d_mjx.io import write_report

    payload = {
      "task": args.task,
      "policy": args.policy,
      "size": args.size,
      "timesteps": args.timesteps,
      "date": datetime.date.today().isoformat(),
      "command": "python benchmarks/critic_warmup.py " + shlex.join(argv if argv is not None else sys.argv[1:]),
      "results": results,
    }
    write_report(payload, args.json)


if __name__ == "__main__":
  main()
