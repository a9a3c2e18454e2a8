"""Training start-up with the evaluation of the starting policy before the first epoch and beside
it (`training.train(first_evaluation_beside=...)`), each with an empty and then a warm
compilation cache, every run in a fresh process.

For each run, from its timing.json and metrics.jsonl: start-up (launch to the first epoch), the
first epoch, launch to the end of the first evaluation after training (what a time to a rolling
policy waits on), the XLA compilation seconds and programs.

  python3 benchmarks/startup_cpu.py --json benchmarks/results/startup_cpu.json

`--compare reset`: Brax's first reset of the envs before the rest of the start-up against beside
it (`training.train(reset_beside=...)`, `compat.first_reset_beside`), each with an empty cache,
alternating, `--repeats` times:

  python3 benchmarks/startup_cpu.py --compare reset --repeats 3 --json benchmarks/results/startup_reset_cpu.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys
import tempfile

# --compare: name -> {setting: (first evaluation beside, first reset beside)}, and the caches each runs with
COMPARISONS = {
  "evaluation": (
    {"evaluation before the first epoch": (False, True), "evaluation beside the first epoch": (True, True)},
    ("empty", "warm"),
  ),
  "reset": (
    {"first reset before the start-up": (True, False), "first reset beside the start-up": (True, True)},
    ("empty",),
  ),
}


def _child(run_dir: str, size: str, beside: bool, cache: str, reset_beside: bool = True) -> dict:
  from tars3d_mjx import training

  training.train(
    "roll",
    pathlib.Path(run_dir),
    env_overrides={"randomize.enabled": True},  # as the full config
    size=size,
    progress=False,
    compile_cache=cache,
    first_evaluation_beside=beside,
    reset_beside=reset_beside,
  )
  timing = json.loads((pathlib.Path(run_dir) / "timing.json").read_text())[-1]
  rows = [json.loads(line) for line in (pathlib.Path(run_dir) / "metrics.jsonl").read_text().splitlines()]
  trained = [r for r in rows if "eval/episode_reward" in r and r["step"] > 0]
  return {
    "startup_s": timing["startup_s"],
    "first_epoch_s": timing["epoch_s"][0],
    "to_first_trained_eval_s": trained[0]["wall_s"],
    "total_s": timing["total_s"],
    "compile_s": timing["compile_s"],
    "compiles": timing["compiles"],
  }


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(
    description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
  )
  ap.add_argument("--size", default="tiny", choices=("tiny", "small"), help="the roll config (default tiny)")
  ap.add_argument("--json", type=pathlib.Path, help="write the table here")
  ap.add_argument(
    "--compare",
    default="evaluation",
    choices=tuple(COMPARISONS),
    help="evaluation: the starting policy's evaluation before or beside the first epoch (empty and warm "
    "cache); reset: the first reset of the envs before or beside the start-up (empty cache)",
  )
  ap.add_argument("--repeats", type=int, default=1, help="runs of each setting, alternating (default 1)")
  ap.add_argument("--child", nargs=5, metavar=("RUN_DIR", "SIZE", "BESIDE", "CACHE", "RESET"), help=argparse.SUPPRESS)
  args = ap.parse_args(argv)
  if args.child:
    run_dir, size, beside, cache, reset = args.child
    print(json.dumps(_child(run_dir, size, beside == "1", cache, reset == "1")))
    return 0
  if args.repeats < 1:
    raise SystemExit(f"--repeats {args.repeats}: give at least 1")
  from tars3d_mjx import bench, io

  settings, caches = COMPARISONS[args.compare]
  rows = {}
  with tempfile.TemporaryDirectory() as tmp:
    for repeat in range(args.repeats):
      for k, (name, (beside, reset)) in enumerate(settings.items()):
        cache_dir = str(pathlib.Path(tmp) / f"cache_{k}_{repeat}")  # each setting fills its own
        for cache in caches:
          label = f"{name}, {cache} cache" + (f", run {repeat + 1}" if args.repeats > 1 else "")
          print(f"{label}: training ...", file=sys.stderr, flush=True)
          run_dir = str(pathlib.Path(tmp) / f"run_{k}_{cache}_{repeat}")
          rows[label] = bench.child_json(
            [sys.executable, __file__, "--child", run_dir, args.size, str(int(beside)), cache_dir, str(int(reset))],
            label,
          )
  cols = [
    ("startup_s", "start-up (s)", ".1f"),
    ("first_epoch_s", "first epoch (s)", ".1f"),
    ("to_first_trained_eval_s", "launch to the first trained evaluation (s)", ".1f"),
    ("total_s", "whole run (s)", ".1f"),
    ("compile_s", "compilation (s)", ".1f"),
    ("compiles", "programs", "d"),
  ]
  print(bench.settings_table(rows, cols))
  if args.json:
    record = {
      "card": bench.card(),
      "date": datetime.date.today().isoformat(),
      "command": "python3 benchmarks/startup_cpu.py " + " ".join(argv if argv is not None else sys.argv[1:]),
      "size": args.size,
      "compare": args.compare,
      "rows": rows,
    }
    io.atomic_write_text(args.json, json.dumps(record, indent=1) + "\n")
  return 0


if __name__ == "__main__":
  sys.exit(main())
