"""The compile_flags stage's runs as the results page's table: per run its `XLA_FLAGS`, start-up,
epochs, evaluations, compilation (with the slowest programs) and the env steps of its evaluations.

Each run directory holds the trainer's timing.json and metrics.jsonl and the stage's
xla_flags.txt (the flags it ran with). The run's name is `flags_NAME`; NAME keys the table
(`base`: XLA's defaults).

  python3 benchmarks/compile_flags_summary.py runs/flags_base runs/flags_llvmpar --json compile_flags.json \
      [--card C] [--date D] [--commit C] [--command C] [--note N]
"""

from __future__ import annotations

import argparse
import json
import pathlib

from tars3d_mjx import rundir
from tars3d_mjx.io import atomic_write_text


def read_run(run: pathlib.Path) -> dict:
  """One run's row: its flags, its timing (the last session's) and its evaluations' env steps."""
  if not run.name.startswith("flags_"):
    raise ValueError(f"{run} is not a compile_flags run (its name starts with flags_)")
  sessions = rundir.timing_sessions(run)
  if not sessions:
    raise ValueError(f"{run} has no timing.json: it stopped before its start-up ended")
  t = sessions[-1]
  flags_path = run / "xla_flags.txt"
  rows = [json.loads(line) for line in (run / rundir.METRICS_FILE).read_text().splitlines() if line.strip()]
  return {
    "xla_flags": flags_path.read_text().strip() if flags_path.is_file() else "",
    "startup_s": t["startup_s"],
    "epoch_s": t["epoch_s"],
    "eval_s": t["eval_s"],
    "compile_s": t["compile_s"],
    "compiles": t["compiles"],
    "slowest_compiles": t.get("slowest_compiles", []),
    "finished": t.get("finished", True),
    "steps": sorted({r["step"] for r in rows if "eval/episode_reward" in r}),
  }


def summarise(runs: list[pathlib.Path]) -> dict:
  out = {run.name.removeprefix("flags_"): read_run(run) for run in runs}
  if "base" not in out:
    raise ValueError(f"no flags_base run among {', '.join(r.name for r in runs)}: the table compares against it")
  return out


def main(argv=None) -> None:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("runs", nargs="+", type=pathlib.Path)
  ap.add_argument("--json", required=True, type=pathlib.Path)
  for key in ("card", "date", "commit", "command", "note"):
    ap.add_argument(f"--{key}")
  args = ap.parse_args(argv)
  try:
    data = {k: getattr(args, k) for k in ("card", "date", "commit", "command", "note") if getattr(args, k)}
    data["runs"] = summarise(args.runs)
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"compile_flags_summary: {e}") from None
  atomic_write_text(args.json, json.dumps(data, indent=1) + "\n")
  for name, r in data["runs"].items():
    print(
      f"{name:>12}  start-up {r['startup_s']:.1f} s  first epoch {r['epoch_s'][0]:.1f} s  compile {r['compile_s']:.1f} s"
    )


if __name__ == "__main__":
  main()
