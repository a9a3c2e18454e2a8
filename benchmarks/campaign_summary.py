"""The evaluations of training runs, from their own logs, as one table and one JSON file.

For each run directory: every evaluation row of its metrics.jsonl (env steps, seconds since the
trainer started, mean forward speed per step, episode length), the first evaluation at the bar
(`--speed`, with episodes lasting at least `--min-length` of their limit, a proxy for falls
< 5 %), and the timing breakdown the trainer logs at its end where the run got that far.

Usage: python benchmarks/campaign_summary.py runs/a runs/b ... [--speed 0.5] [--stage NAME] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import pathlib


def eval_rows(records: list[dict], limit: int = 1000, extra: dict[str, str] | None = None) -> list[dict]:
  """The evaluation rows of a run's metrics.jsonl records: env steps, seconds, mean forward speed
  per step (Brax logs the episode sum), episode length, and each `extra` name's metric (rounded)."""
  rows = []
  for r in records:
    if "eval/episode_forward_speed" not in r:
      continue
    length = r.get("eval/avg_episode_length", limit)
    rows.append(
      {
        "step": r["step"],
        "wall_s": round(r["wall_s"], 1),
        "speed_m_s": round(r["eval/episode_forward_speed"] / max(length, 1.0), 4),
        "episode_length": length,
        **{name: round(r.get(key, 0.0), 3) for name, key in (extra or {}).items()},
      }
    )
  return rows


def read_run(run: pathlib.Path, speed: float, min_length: float) -> dict:
  path = run / "metrics.jsonl"
  records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []
  config = json.loads((run / "config.json").read_text()) if (run / "config.json").is_file() else {}
  limit = int(config.get("ppo_config", {}).get("episode_length", 1000))
  evals = eval_rows(records, limit)
  hit = next((e for e in evals if e["speed_m_s"] >= speed and e["episode_length"] >= min_length * limit), None)
  timing_path = run / "timing.json"
  timing = json.loads(timing_path.read_text()) if timing_path.is_file() else None
  return {
    "run": run.name,
    "seed": config.get("ppo_config", {}).get("seed"),
    "size": config.get("size"),
    "progress_dt": config.get("env_config", {}).get("reward", {}).get("progress_dt"),
    "evals": evals,
    "bar": {"speed_m_s": speed, "min_episode_fraction": min_length},
    "first_at_bar": hit,
    "timing": timing,
  }


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("runs", nargs="+")
  parser.add_argument("--speed", type=float, default=0.5)
  parser.add_argument("--min-length", type=float, default=0.95)
  parser.add_argument("--stage", default="")
  parser.add_argument("--json")
  args = parser.parse_args(argv)
  rows = [read_run(pathlib.Path(r), args.speed, args.min_length) for r in args.runs]
  for row in rows:
    hit = row["first_at_bar"]
    at_bar = f"{hit['speed_m_s']:.3f} m/s at {hit['step']:,} steps, {hit['wall_s']:.0f} s" if hit else "not reached"
    trail = ", ".join(f"{e['step'] / 1e6:.1f}M:{e['speed_m_s']:.2f}" for e in row["evals"])
    print(f"{row['run']:>22}  bar {args.speed} m/s: {at_bar}  | {trail}")
  if args.json:
    from tars3d_mjx.io import atomic_write_text

    atomic_write_text(args.json, json.dumps({"stage": args.stage, "runs": rows}, indent=2))


if __name__ == "__main__":
  main()
