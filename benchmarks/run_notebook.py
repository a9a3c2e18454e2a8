"""Execute notebooks/tars3d_colab.ipynb from its first cell to its last, as Colab's Runtime > Run all
does, and record its wall time per section.

The notebook runs in a fresh Jupyter kernel (nbclient), from this checkout, with its runs and
sweeps under --dir. A failing cell stops it and prints the cell and its traceback (exit code 1).
At the end the notebook's own `runs/notebook_times.json` (backend, device, config size, seconds
per section) is printed as a table and, with --json, written there with the card, date and
command added; --executed keeps the executed notebook (its outputs: curves, tables, video).

Usage: python benchmarks/run_notebook.py [--smoke] [--dir DIR] [--json F] [--executed F.ipynb]
       [--cell-timeout S]
  --smoke   TARS3D_NOTEBOOK_SMOKE=1: the tiny config and a few episodes (minutes on a CPU)
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import shlex
import subprocess
import sys
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "notebooks" / "tars3d_colab.ipynb"


def execute(work: pathlib.Path, smoke: bool, cell_timeout: int = 1800):
  """Run every cell of the notebook in a new kernel, its runs under `work`; returns (the executed
  notebook, its notebook_times.json). Raises nbclient's CellExecutionError on a failing cell."""
  import nbclient
  import nbformat

  env = {"TARS3D_NOTEBOOK_SMOKE": "1" if smoke else "0", "TARS3D_CHECKOUT": str(REPO), "TARS3D_NOTEBOOK_DIR": str(work)}
  saved = {k: os.environ.get(k) for k in env}
  os.environ.update(env)  # the kernel inherits this process's environment
  try:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
      nb, timeout=cell_timeout, kernel_name="python3", resources={"metadata": {"path": str(work)}}
    )
    client.execute()
  finally:
    for k, v in saved.items():
      if v is None:
        os.environ.pop(k, None)
      else:
        os.environ[k] = v
  return nb, json.loads((work / "runs" / "notebook_times.json").read_text())


def card() -> str:
  """The GPU's name where nvidia-smi answers, else the CPU's description."""
  try:
    out = subprocess.run(
      ["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True, text=True, timeout=30
    )
    if out.returncode == 0 and out.stdout.strip():
      return out.stdout.strip().splitlines()[0]
  except (OSError, subprocess.TimeoutExpired):
    pass
  import platform

  return f"{os.cpu_count()}-core CPU ({platform.machine().replace('_', '-')})"


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--smoke", action="store_true", help="the tiny config (TARS3D_NOTEBOOK_SMOKE=1)")
  parser.add_argument("--dir", default="runs/notebook", help="where the notebook's runs and sweeps go")
  parser.add_argument("--json", help="write the wall time per section here, with card, date and command")
  parser.add_argument("--executed", help="write the executed notebook (with its outputs) here")
  parser.add_argument("--cell-timeout", type=int, default=1800, help="seconds one cell may run")
  args = parser.parse_args(argv)
  if args.cell_timeout < 1:
    parser.error(f"--cell-timeout {args.cell_timeout} must be at least 1 s")
  import nbclient.exceptions
  import nbformat

  work = pathlib.Path(args.dir).resolve()
  work.mkdir(parents=True, exist_ok=True)
  t0 = time.time()
  try:
    nb, times = execute(work, args.smoke, args.cell_timeout)
  except nbclient.exceptions.CellExecutionError as e:
    print(f"the notebook stopped at a failing cell after {time.time() - t0:.0f} s:\n{e}", file=sys.stderr)
    return 1
  wall = time.time() - t0
  print(f"{times['size']} config on {times['backend']} ({times['device']}), jax {times['jax']}")
  print("| section | wall time (s) |\n| --- | ---: |")
  for name, s in times["seconds"].items():
    print(f"| {name} | {s:.0f} |")
  print(f"| whole notebook (kernel start included) | {wall:.0f} |")
  from tars3d_mjx.io import atomic_write_text

  if args.executed:
    atomic_write_text(args.executed, nbformat.writes(nb))
  if args.json:
    payload = dict(
      times,
      total_s=round(wall, 1),
      card=card(),
      date=datetime.datetime.now(datetime.timezone.utc).date().isoformat(),
      command="python benchmarks/run_notebook.py " + shlex.join(argv if argv is not None else sys.argv[1:]),
    )
    atomic_write_text(args.json, json.dumps(payload, indent=1) + "\n")
  return 0


if __name__ == "__main__":
  sys.exit(main())
