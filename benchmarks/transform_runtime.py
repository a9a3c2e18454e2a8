"""A commanded policy on the transform schedule through the robot runtime, from many starts.

Each start is drawn like the env's reset (joint and velocity noise) and runs the exported policy
through the runtime loop (`tars3d_mjx.runtime.loop`: estimator, safety layer, rate limits) on the
`sim` backend stepping the physics the run trained with, on the nominal robot, following the
schedule walk 5 s, roll 5 s, walk 5 s, roll 5 s (`tars3d eval`'s). Per start: a fall (the axle low
or tipped: the env's rules for both modes), each transition's time from the loop's summary (the
measured hips performing the new mode for 10 steps), and the speed while each mode is commanded.
`--state truth` feeds the policy the true axle velocity and position instead of the estimator's:
the difference between the two is the estimator's share of the gap to MJX.

  python3 benchmarks/transform_runtime.py --policy policies/transform.npz \\
      --config benchmarks/results/transform_h100_config.json --starts 16 --json transform_runtime.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import sys

import numpy as np


def measure(
  policy_path, run_config: dict, starts: int, seed: int = 0, progress: bool = True, state: str = "estimator"
) -> dict:
  from tqdm.auto import tqdm

  from tars3d_mjx import evaluate, modes, robustness, rundir
  from tars3d_mjx.runtime import Policy

  env = rundir.env_from_run(run_config, {"randomize.enabled": False})
  policy = Policy.load(policy_path)
  if not policy.spec.takes_command:
    raise SystemExit(f"transform_runtime: {policy_path} takes no mode command (a transform policy does)")
  schedule = modes.parse_schedule(evaluate.TRANSFORM_SCHEDULE)
  seconds = sum(s for _, s in schedule)
  runs = []
  for i in tqdm(range(starts), desc="runtime starts", disable=not progress):
    runs.append(
      robustness.runtime_episode(
        policy, policy.spec, env.config, env.init_joints, {}, seconds, seed + i, mode_schedule=schedule, state=state
      )
    )
  ends = np.cumsum([s for _, s in schedule])
  phases = [f"{m} {a:g}-{b:g} s" for (m, _), a, b in zip(schedule, np.concatenate([[0.0], ends[:-1]]), ends)]
  fall_phase = [int(np.searchsorted(ends, r["fall_s"], side="left")) for r in runs if r["fell"]]
  directions = {}
  for r in runs:
    for t in r["transitions"]:
      directions.setdefault(t["direction"], []).append(t["time_s"])
  return {
    "starts": starts,
    "seconds": seconds,
    "schedule": evaluate.TRANSFORM_SCHEDULE,
    "state": state,
    "physics": {k: env.config.physics[k] for k in ("integrator", "solver_iterations", "max_contact_points")},
    "fall_rate": float(np.mean([r["fell"] for r in runs])),
    # The share of the falls in each phase of the schedule.
    "falls_by_phase": {p: fall_phase.count(i) / max(len(fall_phase), 1) for i, p in enumerate(phases)},
    "transitions": {
      d: {
        "count": len(times),
        "success_rate": float(np.mean([t is not None for t in times])),
        "median_time_s": float(np.median([t for t in times if t is not None]))
        if any(t is not None for t in times)
        else None,
      }
      for d, times in sorted(directions.items())
    },
    "speed_by_mode_m_s": {
      m: float(np.mean([r["speed_by_mode_m_s"][m] for r in runs if m in r["speed_by_mode_m_s"]])) for m in modes.MODES
    },
    "runs": runs,
  }


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("--policy", default="policies/transform.npz")
  parser.add_argument("--config", required=True, help="the run's config.json (its env: physics, noise, termination)")
  parser.add_argument("--starts", type=int, default=16)
  parser.add_argument("--seed", type=int, default=0)
  from tars3d_mjx.runtime import loop

  parser.add_argument(
    "--state",
    choices=loop.STATE_SOURCES,
    default="estimator",
    help="the observation's axle velocity and position: the runtime's estimator (as on the robot) or the true ones",
  )
  parser.add_argument("--json")
  args = parser.parse_args(argv)
  if args.starts < 1:
    raise SystemExit(f"transform_runtime: --starts {args.starts}: at least 1")
  from tars3d_mjx.io import atomic_write_text

  config = json.loads(pathlib.Path(args.config).read_text())
  result = measure(args.policy, config, args.starts, args.seed, state=args.state)
  result.update(
    policy=args.policy,
    date=datetime.date.today().isoformat(),
    card=f"{os.cpu_count()}-core CPU ({platform.machine()})",
    command="python3 benchmarks/transform_runtime.py " + " ".join(argv if argv is not None else sys.argv[1:]),
  )
  by_phase = ", ".join(f"{p} {share:.0%}" for p, share in result["falls_by_phase"].items())
  print(f"falls {result['fall_rate']:.0%} of {args.starts} starts (by phase: {by_phase})")
  for d, t in result["transitions"].items():
    median = "-" if t["median_time_s"] is None else f"{t['median_time_s']:.2f} s"
    print(f"{d}: {t['success_rate']:.0%} of {t['count']} reached, median {median}")
  print("speed: " + ", ".join(f"{m} {v:.3f} m/s" for m, v in result["speed_by_mode_m_s"].items()))
  if args.json:
    atomic_write_text(pathlib.Path(args.json), json.dumps(result, indent=1) + "\n")
  return 0


if __name__ == "__main__":
  sys.exit(main())
