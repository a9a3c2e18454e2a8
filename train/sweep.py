"""Sweep reward weights: one training run per override dict, each in its own run directory.

  python train/sweep.py --task roll --grid reward.scales.spin=0.0,0.1,0.3 reward.scales.heading=0.5,1.0
  python train/sweep.py --task walk --runs sweeps/walk.json      # a JSON list of override dicts

Every combination is validated before the first run starts; a run that already finished is
skipped and one that was killed resumes, so a sweep can be restarted at will.
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib

import tars3d_mjx
from tars3d_mjx import rundir, training
from tars3d_mjx.config import apply_overrides, parse_value


def grid(items: list[str]) -> list[dict]:
  """['a=1,2', 'b=x'] -> [{'a': 1, 'b': 'x'}, {'a': 2, 'b': 'x'}]."""
  axes = []
  for item in items:
    key, sep, values = item.partition("=")
    if not sep:
      raise ValueError(f"grid axis {item!r} is not key=v1,v2,...")
    axes.append([(key, parse_value(v)) for v in values.split(",")])
  return [dict(combo) for combo in itertools.product(*axes)]


def run_name(overrides: dict) -> str:
  return "_".join(f"{k.split('.')[-1]}={v}" for k, v in overrides.items()) or "default"


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--task", choices=tars3d_mjx.ENV_NAMES, default="roll")
  parser.add_argument("--grid", nargs="*", default=[], metavar="KEY=V1,V2")
  parser.add_argument("--runs", help="JSON file: a list of override dicts")
  parser.add_argument("--out", default="sweeps")
  parser.add_argument("--size", choices=("auto", "full", "small", "tiny"), default="auto")
  args = parser.parse_args(argv)
  runs = json.loads(pathlib.Path(args.runs).read_text()) if args.runs else grid(args.grid)
  for overrides in runs:  # fail on any bad key before anything compiles
    apply_overrides(tars3d_mjx.default_config(args.task), overrides, what=f"{args.task} env config")
  size = None if args.size == "auto" else args.size
  for overrides in runs:
    run_dir = pathlib.Path(args.out) / args.task / run_name(overrides)
    resume = bool(rundir.checkpoint_steps(run_dir))
    summary = training.train(args.task, run_dir, overrides, size=size, resume=resume)
    print(f"{run_dir}: step {summary['step']:,} of {summary['total_steps']:,}")


if __name__ == "__main__":
  main()
