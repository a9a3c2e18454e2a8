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


def noisy_sim_speeds(policy, spec, initial, episodes, seconds, seed=0):
  """Forward speeds of `episodes` runtime-sim runs, each from a start drawn like the env's reset
  (uniform +-0.05 rad on free hips, +-3 mm on slides, +-0.05 on every velocity)."""
  import mujoco

  from tars3d_mjx import constants as c
  from tars3d_mjx import envs
  from tars3d_mjx.runtime import loop
  from tars3d_mjx.runtime.sim import SimBackend

  noise = envs.base.default_config().noise
  rng = np.random.default_rng(seed)
  span = np.array([noise.init_joint_rad] * len(c.HIP_JOINTS) + [noise.init_slide_m] * len(c.SLIDE_JOINTS))
  speeds = []
  for _ in range(episodes):
    joints = np.where(spec.locked_mask, spec.locked_value, initial + rng.uniform(-span, span))
    backend = SimBackend(initial_joints=joints)
    backend.data.qvel[:] = rng.uniform(-1, 1, backend.model.nv) * noise.init_vel
    mujoco.mj_forward(backend.model, backend.data)
    speeds.append(loop.run(policy.action, backend, spec, seconds)["forward_speed_m_s"])
  return np.array(speeds)


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--policy", required=True)
  parser.add_argument("--mjx-eval", help="eval JSON written by `tars3d eval --json`")
  parser.add_argument(
    "--run-dir",
    help="the run the policy came from: also roll it out in MJX from the runtime's "
    "own start (no reset noise), the like-for-like comparison",
  )
  parser.add_argument("--seconds", type=float, default=10.0)
  parser.add_argument(
    "--episodes", type=int, default=32, help="runtime sim episodes, each from a start drawn like the env's reset noise"
  )
  parser.add_argument("--no-dynamixel", action="store_true")
  parser.add_argument("--json")
  args = parser.parse_args()
  if not (args.mjx_eval or args.run_dir):
    raise SystemExit("give --mjx-eval eval.json or --run-dir runs/NAME")
  mjx_eval, mjx_same_start = None, None
  if args.run_dir:
    import tars3d_mjx
    from tars3d_mjx import evaluate, rundir
    from tars3d_mjx.config import apply_overrides

    env, jax_policy, _ = evaluate.load_policy(args.run_dir)
    quiet = apply_overrides(env.config, {"noise.init_joint_rad": 0.0, "noise.init_slide_m": 0.0, "noise.init_vel": 0.0})
    mjx_eval = evaluate.rollout_metrics(env, jax_policy, args.episodes, args.seconds)  # the run's own reset noise
    quiet_env = tars3d_mjx.make_env(rundir.read_run_config(args.run_dir)["task"], config=quiet)
    mjx_same_start = evaluate.rollout_metrics(quiet_env, jax_policy, 1, args.seconds)
  if args.mjx_eval:
    mjx_eval = json.load(open(args.mjx_eval))
  from tars3d_mjx.runtime import Policy, loop
  from tars3d_mjx.runtime.sim import SimBackend

  policy = Policy.load(args.policy)
  spec = policy.spec
  initial = np.where(spec.locked_mask, spec.locked_value, 0.0)
  summary = loop.run(policy.action, SimBackend(initial_joints=initial), spec, args.seconds)
  rows = {
    "mjx_eval_episodes": mjx_eval["episodes"],
    "mjx_eval_speed_m_s": mjx_eval["forward_speed_m_s"],
    "mjx_eval_speed_std": mjx_eval.get("forward_speed_std", float("nan")),
    "mjx_eval_fall_rate": mjx_eval["fall_rate"],
    "sim_speed_m_s": summary["forward_speed_m_s"],
    "sim_faults": len(summary["faults"]),
  }
  speeds = noisy_sim_speeds(policy, spec, initial, args.episodes, args.seconds)
  rows.update(
    {
      "sim_episodes": len(speeds),
      "sim_noisy_mean_speed_m_s": float(np.mean(speeds)),
      "sim_noisy_speed_std": float(np.std(speeds)),
    }
  )
  rows["sim_noisy_vs_mjx_eval"] = rows["sim_noisy_mean_speed_m_s"] / rows["mjx_eval_speed_m_s"] - 1.0
  rows["sim_vs_mjx"] = rows["sim_speed_m_s"] / rows["mjx_eval_speed_m_s"] - 1.0
  if mjx_same_start is not None:
    rows["mjx_same_start_speed_m_s"] = mjx_same_start["forward_speed_m_s"]
    rows["sim_vs_mjx_same_start"] = rows["sim_speed_m_s"] / mjx_same_start["forward_speed_m_s"] - 1.0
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
    rows.update(
      {
        "dxl_speed_m_s": float(moved[0] / args.seconds),
        "dxl_jitter_p99_ms": dxl["jitter_p99_ms"],
        "dxl_period_p99_ms": dxl["period_p99_ms"],
        "dxl_faults": len(dxl["faults"]),
        "dxl_steps": dxl["steps"],
      }
    )
  for k, v in rows.items():
    print(f"{k:<22} {v:.4g}" if isinstance(v, float) else f"{k:<22} {v}")
  if args.json:
    from tars3d_mjx.io import atomic_write_text

    atomic_write_text(args.json, json.dumps({"policy": args.policy, "seconds": args.seconds, "rows": rows}, indent=2))


if __name__ == "__main__":
  main()
