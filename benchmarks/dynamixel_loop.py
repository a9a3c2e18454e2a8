"""The 100 Hz loop through the real dynamixel-sdk against the servo-bus emulator: loop-period
jitter, faults and distance rolled by the scripted pattern. Prints a table, writes JSON.

Usage: python benchmarks/dynamixel_loop.py [--seconds 10] [--json out.json]
"""

import argparse
import json

import numpy as np

import tars3d_mjx
from tars3d_mjx import controllers
from tars3d_mjx.runtime import loop
from tars3d_mjx.runtime.dynamixel import DynamixelBackend
from tars3d_mjx.runtime.emulator import ServoBusEmulator


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--seconds", type=float, default=10.0)
  parser.add_argument("--json")
  args = parser.parse_args()
  env = tars3d_mjx.make_env("roll")
  emulator = ServoBusEmulator(initial_joints=np.asarray(env.init_joints))
  try:
    backend = DynamixelBackend(emulator.port_name)
    start = emulator.ground_truth()["centre"]
    summary = loop.run(
      lambda o: controllers.wheel_roll_action(np, o), backend, env.task_spec, args.seconds, realtime=True
    )
    moved = emulator.ground_truth()["centre"] - start
  finally:
    emulator.close()
  rows = {
    "seconds": args.seconds,
    "steps": summary["steps"],
    "loop jitter p99 (ms)": summary["jitter_p99_ms"],
    "period p99 (ms)": summary["period_p99_ms"],
    "faults": len(summary["faults"]),
    "forward distance (m)": float(moved[0]),
    "forward speed (m/s)": float(moved[0] / args.seconds),
  }
  for k, v in rows.items():
    print(f"{k:<24} {v:.4g}" if isinstance(v, float) else f"{k:<24} {v}")
  if args.json:
    with open(args.json, "w") as f:
      json.dump({"rows": rows, "faults": summary["faults"]}, f, indent=2)


if __name__ == "__main__":
  main()
