"""How much of the friction cone a policy's gait uses: ground-contact forces through the robot
runtime's `sim` backend (C MuJoCo, the physics the run trained with), on the nominal floor and on
floors of lower friction (the `friction_low` robustness case and between).

Per floor: the forward speed, the normal-force-weighted mean of |f_t| / f_n over every contact of
every physics step, the share of the normal force whose contact asks more than a given traction
ratio (0.5: what the `friction_low` floor can give) and the share at the cone's edge
(|f_t| >= 0.95 mu f_n: sliding or about to).

  python3 benchmarks/traction.py runs/roll_s0 --frictions 1.0 0.75 0.5 --starts 2 --json traction.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os

import mujoco
import numpy as np

from tars3d_mjx import robustness, rundir
from tars3d_mjx.io import atomic_write_text
from tars3d_mjx.runtime import sim
from tars3d_mjx.runtime.policy import Policy


def contact_forces(model, data) -> np.ndarray:
  """[contacts, 3]: (f_n, |f_t|, mu) of each contact carrying load, in its contact frame."""
  f6 = np.zeros(6)
  out = []
  for i in range(data.ncon):
    mujoco.mj_contactForce(model, data, i, f6)
    if f6[0] > 1e-6:
      out.append((f6[0], float(np.hypot(f6[1], f6[2])), data.contact[i].friction[0]))
  return np.array(out).reshape(-1, 3)


def traction(run_dir, frictions, starts: int, seconds: float, demand: float = 0.5, policy_path=None) -> list[dict]:
  """One row per friction factor (of every geom's sliding friction, as the robustness cases
  scale it): `starts` runtime episodes of the run's exported policy (`policy_path`, by default
  RUN/policy.npz)."""
  run = rundir.read_run_config(run_dir)
  env = robustness.robustness_env(run)
  policy = Policy.load(policy_path or os.path.join(run_dir, "policy.npz"))
  forces: list[np.ndarray] = []
  advance = sim.SimBackend.advance

  def recording_advance(self):
    advance(self)
    forces.append(contact_forces(self.model, self.data))

  rows = []
  sim.SimBackend.advance = recording_advance
  try:
    for friction in frictions:
      forces.clear()
      case = {"friction": friction}
      runs = [
        robustness.runtime_episode(policy, policy.spec, env.config, env.init_joints, case, seconds, seed)
        for seed in range(starts)
      ]
      a = np.concatenate(forces)
      ratio, weight = a[:, 1] / a[:, 0], a[:, 0] / a[:, 0].sum()
      rows.append(
        {
          "friction_factor": friction,
          "mu": float(a[0, 2]),
          "forward_speed_m_s": float(np.mean([r["speed"] for r in runs])),
          "falls": float(np.mean([r["fell"] for r in runs])),
          "mean_traction_ratio": float(np.average(ratio, weights=weight)),
          f"load_share_above_{demand:g}": float(weight[ratio > demand].sum()),
          "load_share_at_cone_edge": float(weight[ratio >= 0.95 * a[:, 2]].sum()),
        }
      )
  finally:
    sim.SimBackend.advance = advance
  return rows


def main() -> None:
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("run", help="a run directory")
  ap.add_argument("--policy", help="its exported policy (default: RUN/policy.npz)")
  ap.add_argument("--frictions", type=float, nargs="+", default=[1.0, 0.75, 0.5])
  ap.add_argument("--starts", type=int, default=2)
  ap.add_argument("--seconds", type=float, default=10.0)
  ap.add_argument("--json")
  args = ap.parse_args()
  bad = [f for f in args.frictions if f <= 0]
  if bad or args.starts < 1:
    raise SystemExit(f"traction: frictions must be > 0 (got {bad}) and --starts >= 1 (got {args.starts})")
  rows = traction(args.run, args.frictions, args.starts, args.seconds, policy_path=args.policy)
  keys = list(rows[0])
  print("| " + " | ".join(keys) + " |\n|" + " ---: |" * len(keys))
  for r in rows:
    print("| " + " | ".join(f"{r[k]:.3f}" for k in keys) + " |")
  if args.json:
    out = {
      "run": args.run,
      "card": f"{os.cpu_count()}-core CPU (C MuJoCo {mujoco.__version__})",
      "date": datetime.date.today().isoformat(),
      "command": "python3 benchmarks/traction.py "
      + " ".join([args.run, "--frictions", *map(str, args.frictions), "--starts", str(args.starts)]),
      "rows": rows,
    }
    atomic_write_text(args.json, json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
  main()
