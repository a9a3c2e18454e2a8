"""Which of the combined robustness case's factors cost what, through the robot runtime's `sim`
backend: the half-friction floor alone, then with each other factor of the combined case added
to it one at a time, the other factors together on the nominal floor, and the combined case.

A policy that keeps its speed under every single factor may still lose more under two together
(a slippery floor and late servos); the table says which pair does. Runtime episodes only (C
MuJoCo and the numpy policy: an exported `.npz` is all it needs), in the env `tars3d robustness`
runs a policy file in: its task's default config (the physics and reset noise it trained with).

  python3 benchmarks/combined_parts.py policies/roll_robust.npz --starts 64 --workers 2 --json combined_parts.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys

import mujoco

from tars3d_mjx import robustness
from tars3d_mjx.io import atomic_write_text
from tars3d_mjx.runtime.policy import Policy

COMBINED = robustness.CASES["combined"]
SLIPPERY = {"friction": COMBINED["friction"]}
# The combined case's other factors, grouped as the single cases group them.
OTHERS = {
  "mass_high": {"mass": COMBINED["mass"]},
  "hip_torque_low": {"hip_torque": COMBINED["hip_torque"]},
  "latency": {"latency_steps": COMBINED["latency_steps"]},
  "sensor_noise": {"noise": COMBINED["noise"], "imu_bias": COMBINED["imu_bias"]},
}


def part_cases() -> dict:
  """name -> case: nominal, half friction, half friction + each other factor, the others without
  the friction, and the combined case."""
  cases = {"nominal": {}, "friction_low": dict(SLIPPERY)}
  for name, factors in OTHERS.items():
    cases[f"friction_low + {name}"] = {**SLIPPERY, **factors}
  others = {k: v for factors in OTHERS.values() for k, v in factors.items()}
  cases["combined without friction_low"] = others
  cases["combined"] = dict(COMBINED)
  assert {**SLIPPERY, **others} == COMBINED, "the parts must make up the combined case"
  return cases


def measure(policy_path, starts: int, seconds: float, workers: int) -> dict:
  """The part cases' runtime episodes of a policy file, in the env `tars3d robustness` runs a
  policy file in (its task's defaults, its observation history)."""
  policy = Policy.load(policy_path)
  run = robustness.policy_file_run(policy_path)
  env = robustness.robustness_env(run)
  cases = part_cases()
  rows = robustness.runtime_cases(
    policy, policy.spec, env.config, env.init_joints, list(cases), starts, seconds, workers=workers, cases=cases
  )
  robustness.relative(rows)
  return {"policy": str(policy_path), "task": run["task"], "cases": cases, "runtime": rows}


def markdown(result: dict) -> str:
  lines = ["| case | runtime speed (m/s) | vs nominal | falls |", "| --- | ---: | ---: | ---: |"]
  for name, r in result["runtime"].items():
    lines.append(f"| {name} | {r['forward_speed_m_s']:.3f} | {r['speed_vs_nominal']:.2f} | {r['fall_rate']:.2f} |")
  return "\n".join(lines)


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("policies", nargs="+", help="exported walk or roll policies (.npz)")
  ap.add_argument("--starts", type=int, default=32, help="runtime episodes per case (default 32)")
  ap.add_argument("--seconds", type=float, default=10.0)
  ap.add_argument("--workers", type=int, default=1, help="processes for the episodes (same results for any number)")
  ap.add_argument("--json")
  args = ap.parse_args(argv)
  if args.starts < 1 or args.seconds <= 0:
    ap.error(f"--starts must be >= 1 (got {args.starts}) and --seconds > 0 (got {args.seconds})")
  results = []
  for path in args.policies:
    try:
      result = measure(path, args.starts, args.seconds, args.workers)
    except ValueError as e:  # a commanded policy, a bad file
      ap.error(str(e))
    print(f"{path} ({result['task']}), {args.starts} starts per case:\n{markdown(result)}\n", flush=True)
    results.append(result)
  if args.json:
    out = {
      "card": f"{os.cpu_count()}-core CPU (C MuJoCo {mujoco.__version__})",
      "date": datetime.date.today().isoformat(),
      "command": "python3 benchmarks/combined_parts.py "
      + " ".join([*args.policies, "--starts", str(args.starts), "--workers", str(args.workers)]),
      "starts": args.starts,
      "seconds": args.seconds,
      "results": results,
    }
    atomic_write_text(args.json, json.dumps(out, indent=1) + "\n")
  return 0


if __name__ == "__main__":
  sys.exit(main())
