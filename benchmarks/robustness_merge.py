"""Robustness reports of single runs (`tars3d robustness RUN --json F`, one per run, e.g. the
campaign's robustness stages) side by side in one report, as `tars3d robustness RUN RUN ...`
writes it, with its plot.

  python3 benchmarks/robustness_merge.py A.json B.json --json robustness_roll.json \
      --plot robustness_roll.png [--labels L L] [--title T] [--note N] [--card C] [--command C]
"""

from __future__ import annotations

import argparse
import json
import pathlib

from tars3d_mjx import robustness
from tars3d_mjx.io import atomic_write_text


def merge(reports: list[dict], labels: list[str] | None = None) -> dict:
  """{"reports": {"RUN (LABEL)": report}} of single-run reports of the same cases; LABEL is what
  the run trained with unless `labels` gives one per report (two reports of one run, e.g. on two
  machines, need labels to stay apart)."""
  if not reports:
    raise ValueError("no reports to merge")
  if labels is not None and len(labels) != len(reports):
    raise ValueError(f"{len(labels)} labels for {len(reports)} reports; give one label per report")
  cases = list(reports[0]["mjx"])
  out = {}
  for i, rep in enumerate(reports):
    if "reports" in rep:
      raise ValueError(f"{rep.get('title', 'a report')} is already side by side; give single-run reports")
    if list(rep["mjx"]) != cases:
      raise ValueError(f"{rep['run']} has cases {list(rep['mjx'])}, not {cases}")
    key = f"{rep['run']} ({rep['trained_with'] if labels is None else labels[i]})"
    if key in out:
      raise ValueError(f"two reports are both {key!r}; --labels tells them apart")
    out[key] = rep
  return {"reports": out}


def main() -> None:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("reports", nargs="+", type=pathlib.Path)
  ap.add_argument("--json", required=True, type=pathlib.Path)
  ap.add_argument("--labels", nargs="+", help="one label per report, in their order (default: what each trained with)")
  ap.add_argument("--plot", type=pathlib.Path)
  for key in ("title", "note", "card", "command", "date"):
    ap.add_argument(f"--{key}")
  args = ap.parse_args()
  merged = merge([json.loads(p.read_text()) for p in args.reports], args.labels)
  merged.update({k: getattr(args, k) for k in ("title", "note", "card", "command", "date") if getattr(args, k)})
  atomic_write_text(args.json, json.dumps(merged, indent=1) + "\n")
  if args.plot:
    robustness.plot(merged["reports"], args.plot)
  print(robustness.side_by_side(merged["reports"]))


if __name__ == "__main__":
  main()
