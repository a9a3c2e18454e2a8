"""Sim-to-sim: an exported policy in the robot runtime against its MJX evaluation.

1. `sim` backend (plain C MuJoCo, same MJCF), 100 Hz control, as fast as possible, for
   `--seconds`: the runtime's own estimator and observation builder feed the numpy policy.
2. `dynamixel` backend through the real dynamixel-sdk against the Protocol 2.0 emulator (its
   sim in another process), paced at 100 Hz: loop jitter, faults, distance.
Compares both with the MJX evaluation (`tars3d eval --json`, or computed here with --run-dir).
Prints a table, writes JSON.

Usage: python benchmarks/sim_to_sim.py --policy policy.npz (--mjx-eval eval.json | --run-dir runs/NAME)
                                       [--seconds 10] [--json out.json]
"""

import argparse
import json

import numpy as np


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--policy", required=True)
  parser.add_argument("--mjx-eval", help="eval JSON written by `tars3d eval --json`")
  parser.add_argument("--run-dir", help="evaluate this run in MJX here instead (16 episodes)")
  parser.add_argument("--seconds", type=float, default=10.0)
  parser.add_argument("--no-dynamixel", action="store_true")
  parser.add_argument("--json")
  args = parser.parse_args()
  if not (args.mjx_eval or args.run_dir):
    raise SystemExit("give --mjx-eval eval.json or --run-dir runs/NAME")
  if args.mjx_eval:
    mjx_eval = json.load(open(args.mjx_eval))
  else:
    from tars3d_mjx import evaluate
    mjx_eval = evaluate.evaluate(args.run_dir, 16, args.seconds)
  from tars3d_mjx.runtime import Policy, loop
  from tars3d_mjx.runtime.sim import SimBackend
  policy = Policy.load(args.policy)
  spec = loop.RobotSpec.from_policy(policy)
  initial = np.where(spec.locked_mask, spec.locked_value, 0.0)
  summary = loop.run(policy.action, SimBackend(initial_joints=initial), spec, args.seconds)
  rows = {"mjx_eval_speed_m_s": mjx_eval["forward_speed_m_s"], "mjx_eval_fall_rate": mjx_eval["fall_rate"],
          "sim_speed_m_s": summary["forward_speed_m_s"], "sim_faults": len(summary["faults"])}
  rows["sim_vs_mjx"] = rows["sim_speed_m_s"] / rows["mjx_eval_speed_m_s"] - 1.0
  if not args.no_dynamixel:
    from tars3d_mjx.runtime.dynamixel import DynamixelBackend
    from tars3d_mjx.runtime.emulator import ServoBusEmulator
    emulator = ServoBusEmulator(initial_joints=initial)
    try:
      start = emulator.ground_truth()["centre"]
      dxl = loop.run(policy.action, DynamixelBackend(emulator.port_name), spec, args.seconds, realtime=True)
      moved = emulator.ground_truth()["centre"] - start
    finally:
      emulator.close()
    rows.update({"dxl_speed_m_s": float(moved[0] / args.seconds), "dxl_jitter_p99_ms": dxl["jitter_p99_ms"],
                 "dxl_period_p99_ms": dxl["period_p99_ms"], "dxl_faults": len(dxl["faults"]), "dxl_steps": dxl["steps"]})
  for k, v in rows.items():
    print(f"{k:<22} {v:.4g}" if isinstance(v, float) else f"{k:<22} {v}")
  if args.json:
    from tars3d_mjx.io import atomic_write_text
    atomic_write_text(args.json, json.dumps({"policy": args.policy, "seconds": args.seconds, "rows": rows}, indent=2))


if __name__ == "__main__":
  main()
