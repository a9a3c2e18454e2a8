"""Does the overspeed cost hold a roll at its cruise speed? The same roll trained twice with
progress paid up to a cruise speed (`reward.target_speed_m_s`): once with that cap alone, once
with the progress past it costed as much as the same shortfall (`reward.scales.overspeed=-1`),
each on a core of its own, side by side; then each run's last checkpoint evaluated on the
nominal robot (`tars3d eval`). A run folder whose training finished is evaluated as it is; one
stopped part-way goes on from its last checkpoint.

  python3 benchmarks/cruise_hold.py --speed 0.25 --size small --out runs/cruise_hold \
      --json benchmarks/results/cruise_hold_cpu.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import subprocess
import sys

import campaign_summary
import jax

from tars3d_mjx.io import atomic_write_text

SETTINGS = {"cap": [], "hold": ["reward.scales.overspeed=-1.0"]}


def _finished(run: pathlib.Path) -> bool:
  timing = run / "timing.json"
  if not timing.is_file():
    return False
  record = json.loads(timing.read_text())
  return bool((record[-1] if isinstance(record, list) else record).get("finished"))


def train_both(out: pathlib.Path, speed: float, size: str, seed: int) -> dict[str, pathlib.Path]:
  """Train every setting not already finished under `out`, side by side, one core each."""
  runs, procs = {}, []
  cores = sorted(os.sched_getaffinity(0))
  for i, (name, extra) in enumerate(SETTINGS.items()):
    run = out / f"roll_{name}"
    runs[name] = run
    if _finished(run):
      print(f"{run}: trained, evaluated as it is", file=sys.stderr)
      continue
    command = [sys.executable, "-m", "tars3d_mjx.cli", "train"]
    if any((run / "checkpoints").glob("*")):  # stopped part-way: on from its last checkpoint
      command += ["--resume", str(run)]
    else:
      command += ["--task", "roll", "--size", size, "--seed", str(seed), "--out", str(run)]
      command += ["--set", f"reward.target_speed_m_s={speed}", *extra]
    core = str(cores[i % len(cores)])
    log = open(out / f"{name}.log", "w")
    procs.append((run, subprocess.Popen(["taskset", "-c", core, *command], stdout=log, stderr=subprocess.STDOUT)))
  for run, proc in procs:
    if proc.wait() != 0:
      raise SystemExit(f"training {run} failed (exit {proc.returncode}); its log: {run.parent}")
  return runs


def evaluate(run: pathlib.Path, episodes: int) -> dict:
  path = run / "eval_nominal.json"
  subprocess.run(
    [sys.executable, "-m", "tars3d_mjx.cli", "eval", str(run), "--episodes", str(episodes), "--json", str(path)],
    check=True,
  )
  return json.loads(path.read_text())


def curve(run: pathlib.Path) -> list[dict]:
  """Brax's evaluations during training, with each episode's overspeed cost (Brax sums each reward
  term over an episode)."""
  rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
  return campaign_summary.eval_rows(rows, extra={"overspeed": "eval/episode_reward/overspeed"})


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--speed", type=float, default=0.25, help="the cruise speed, m/s")
  ap.add_argument("--size", default="small", choices=("tiny", "small", "full"))
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--episodes", type=int, default=16)
  ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/cruise_hold"))
  ap.add_argument("--json", type=pathlib.Path)
  args = ap.parse_args(argv)
  if args.speed <= 0:
    ap.error(f"--speed {args.speed}: a cruise speed is > 0 m/s")
  args.out.mkdir(parents=True, exist_ok=True)
  runs = train_both(args.out, args.speed, args.size, args.seed)
  rows = {}
  for name, run in runs.items():
    ev = evaluate(run, args.episodes)
    rows[name] = {
      "set": [f"reward.target_speed_m_s={args.speed}", *SETTINGS[name]],
      "curve": curve(run),
      "eval": {
        k: ev[k]
        for k in ("step", "episodes", "forward_speed_m_s", "forward_speed_std", "fall_rate", "cost_of_transport")
      },
    }
  print("| setting | speed (m/s) | falls | CoT |\n| --- | ---: | ---: | ---: |")
  for name, r in rows.items():
    e = r["eval"]
    print(
      f"| {name} | {e['forward_speed_m_s']:.3f} +- {e['forward_speed_std']:.3f} | {e['fall_rate']:.0%} | {e['cost_of_transport']:.2f} |"
    )
  if args.json:
    record = {
      "card": f"{os.cpu_count()}-core CPU ({platform.machine().replace('_', '-')}), jax {jax.__version__}",
      "date": datetime.date.today().isoformat(),
      "speed_m_s": args.speed,
      "size": args.size,
      "seed": args.seed,
      "command": "python3 benchmarks/cruise_hold.py " + " ".join(argv if argv is not None else sys.argv[1:]),
      "runs": rows,
    }
    atomic_write_text(args.json, json.dumps(record, indent=1) + "\n")
  return 0


if __name__ == "__main__":
  sys.exit(main())
