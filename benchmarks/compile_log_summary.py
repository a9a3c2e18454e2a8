"""Where XLA's compile time goes, from the timers XLA logs at VLOG level 1 (the compile_flags
stage's `COMPILE_LOG=1` keeps them as $OUT/flags_NAME_compile_log.txt): per program, the seconds
of each timed part (HLO passes, code generation, the assembler, autotuning), slowest first.

A timer line reads `I1224 18:27:56.569143 5893 cpu_compiler.cc:2094] Compiling [jit__fun] for CPU
using JIT time: 6.28 s (6276440 us) (cumulative: ...)`: the part is the text before `time:` with
the program's name (in brackets) taken out. A program compiled twice (jit(_fun) is every pmapped
program of Brax) is kept apart by the order it compiled in.

  python3 benchmarks/compile_log_summary.py flags_base_compile_log.txt [--top 6] [--json F]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import re

from tars3d_mjx.io import atomic_write_text

TIMER = re.compile(r"\] (?P<label>.+?) time: (?P<value>[\d.]+) (?P<unit>us|ms|s|min|h)\b")
PROGRAM = re.compile(r"\[(?P<name>[^\]]+)\]")
UNITS = {"us": 1e-6, "ms": 1e-3, "s": 1.0, "min": 60.0, "h": 3600.0}
# The timer that spans a whole compilation of one program on the backend (the others are its parts).
WHOLE = re.compile(r"^Compiling \[\] for \w+")


def parse(lines) -> list[dict]:
  """Per program compiled, in order: {"program", "index", "parts": {label: seconds}}. A part
  timed before its program's whole-compilation timer belongs to the next program of that name."""
  programs: list[dict] = []
  open_by_name: dict[str, dict] = {}
  count: dict[str, int] = {}
  for line in lines:
    m = TIMER.search(line)
    if not m:
      continue
    label = m["label"]
    name_match = PROGRAM.search(label)
    name = name_match["name"] if name_match else "(unnamed)"
    part = PROGRAM.sub("[]", label)
    seconds = float(m["value"]) * UNITS[m["unit"]]
    program = open_by_name.get(name)
    if program is None:
      program = {"program": name, "index": count.get(name, 0), "parts": {}}
      count[name] = program["index"] + 1
      programs.append(program)
      open_by_name[name] = program
    program["parts"][part] = program["parts"].get(part, 0.0) + seconds
    if WHOLE.match(part):
      del open_by_name[name]  # the next timers of this name are another compilation
  for p in programs:
    p["total_s"] = max((s for part, s in p["parts"].items() if WHOLE.match(part)), default=sum(p["parts"].values()))
  return programs


def main(argv=None) -> None:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("log", type=pathlib.Path)
  ap.add_argument("--top", type=int, default=6, help="programs shown, slowest first")
  ap.add_argument("--json", type=pathlib.Path)
  args = ap.parse_args(argv)
  if not args.log.is_file():
    raise SystemExit(f"compile_log_summary: no log at {args.log}")
  programs = parse(args.log.read_text(errors="replace").splitlines())
  if not programs:
    raise SystemExit(
      f"compile_log_summary: no XLA timer lines in {args.log} (run with TF_CPP_MIN_LOG_LEVEL=0 and "
      "TF_CPP_VMODULE naming the compiler's files, as the compile_flags stage's COMPILE_LOG=1 does)"
    )
  slowest = sorted(programs, key=lambda p: -p["total_s"])
  for p in slowest[: args.top]:
    print(f"{p['program']} #{p['index']}: {p['total_s']:.2f} s")
    for part, s in sorted(p["parts"].items(), key=lambda kv: -kv[1]):
      print(f"    {s:9.3f} s  {part}")
  if args.json:
    atomic_write_text(args.json, json.dumps({"log": str(args.log), "programs": slowest}, indent=1) + "\n")


if __name__ == "__main__":
  main()
