"""Robustness reports of single runs (`tars3d robustness RUN --json F`, one per run, e.g. the
campaign's robustness stages) side by side in one report, as `tars3d robustness RUN RUN ...`
writes it, with its plot.

  python3 benchmarks/robustness_merge.py A.json B.json --json robustness_roll_h100.json \
      --plot robustness_roll_h100.png [--title T] [--note N] [--card C] [--command C]
"""

from __future__ import annotations

import argparse
import json
import pathlib

from tars3d_mjx import robustness
from tars3d_mjx.io import atomic_write_text


def merge(reports: list[dict]) -> dict:
  """{"reports": {"RUN (trained with)": report}} of single-run reports of the same cases."""
  if not reports:
    raise ValueError("no reports to merge")
  cases = list(reports[0]["mjx"])
  out = {}
  for rep in reports:
    if "reports" in rep:
      raise ValueError(f"{rep.get('title', 'a report')} is already side by side; give single-run reports")
    if list(rep["mjx"]) != cases:
      raise ValueError(f"{rep['run']} has cases {list(rep['mjx'])}, not {cases}")
    out[f"{rep['run']} ({rep['trained_with']})"] = rep
  return {"reports": out}


def main() -> None:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("reports", nargs="+", type=pathlib.Path)
  ap.add_argument("--json", required=True, type=pathlib.Path)
  ap.add_argument("--plot", type=pathlib.Path)
  for key in ("title", "note", "card", "command", "date"):
    ap.add_argument(f"--{key}")
  args = ap.parse_args()
  merged = merge([json.loads(p.read_text()) for p in args.reports])
  merged.update({k: getattr(args, k) for k in ("title", "note", "card", "command", "date") if getattr(args, k)})
  atomic_write_text(args.json, json.dumps(merged, indent=1) + "\n")
  if args.plot:
    robustness.plot(merged["reports"], args.plot)
  print(robustness.side_by_side(merged["reports"]))


if __name__ == "__main__":
  main()
