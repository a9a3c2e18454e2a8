"""Time to the rolling bar from training runs' own logs: the first of Brax's deterministic
evaluations whose mean forward speed reaches `--speed` (default 0.45 m/s, the training issue's
bar) with episodes lasting at least `--min-length` of their limit (a proxy for falls < 5 %).

Reads each run's metrics.jsonl (written by `tars3d train`); `wall_s` there counts from the
trainer's start, after Python's imports, so compilation is included. For the scaling table, give
runs trained with `--ppo max_devices_per_host=N`: the device count comes from the same log.

Usage: python benchmarks/time_to_rolling.py runs/roll_1gpu runs/roll_2gpu ... [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import pathlib


def first_at_bar(records: list[dict], speed: float, min_length: float, episode_steps: int) -> dict | None:
  """The first eval record at the bar, with its mean speed, or None."""
  for r in records:
    if "eval/episode_forward_speed" not in r:
      continue
    length = r.get("eval/avg_episode_length", episode_steps)
    mean_speed = r["eval/episode_forward_speed"] / max(length, 1.0)  # Brax sums over alive steps
    if mean_speed >= speed and length >= min_length * episode_steps:
      return {"step": r["step"], "wall_s": r["wall_s"], "speed_m_s": mean_speed, "episode_length": length}
  return None


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("runs", nargs="+")
  parser.add_argument("--speed", type=float, default=0.45)
  parser.add_argument("--min-length", type=float, default=0.95)
  parser.add_argument("--json")
  args = parser.parse_args(argv)
  rows = []
  for run in map(pathlib.Path, args.runs):
    path = run / "metrics.jsonl"
    if not path.is_file():
      raise SystemExit(f"{path} not found: is {run} a tars3d run directory?")
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    config = json.loads((run / "config.json").read_text())
    steps = int(config["ppo_config"]["episode_length"])
    devices = next((r["num_devices"] * r.get("num_processes", 1) for r in records if "num_devices" in r), None)
    hit = first_at_bar(records, args.speed, args.min_length, steps)
    rows.append({"run": str(run), "devices": devices, **(hit or {"step": None, "wall_s": None})})
  print(
    f"| run | devices | first eval at >= {args.speed} m/s | env steps | s from start |\n| --- | ---: | ---: | ---: | ---: |"
  )
  for r in rows:
    reached = f"{r['speed_m_s']:.3f} m/s" if r.get("speed_m_s") else "not reached"
    steps = f"{r['step']:,}" if r["step"] is not None else "-"
    wall = f"{r['wall_s']:.0f}" if r["wall_s"] is not None else "-"
    print(f"| {r['run']} | {r['devices']} | {reached} | {steps} | {wall} |")
  if args.json:
    from tars3d_mjx.io import atomic_write_text

    atomic_write_text(args.json, json.dumps(rows, indent=2))


if __name__ == "__main__":
  main()
