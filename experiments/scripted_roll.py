"""The scripted rolling controller in the MJX `roll` env beside the analytic rimless wheel.

Measures speed, falls and cost of transport over parallel 10 s episodes, then compares the
axle (CoM) height over one spoke cycle with the analytic model's l cos(theta), after phase
alignment, and saves a plot. Prints a table; writes JSON and PNG.

Usage: python experiments/scripted_roll.py [--episodes 8] [--out experiments/scripted_roll] [--set physics.integrator=euler ...]
"""

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import constants as c
from tars3d_mjx import controllers, evaluate
from tars3d_mjx.analytic import rolling


def com_cycle_comparison(env, seconds=10.0, settle_s=3.0, bins=48):
  """(phase [bins], sim height [bins], analytic height [bins], RMS m): the axle height against
  the wheel's rotation modulo one spoke (2 alpha = 45 deg), sim phase-shifted to best match."""

  def run(rng):
    s = env.reset(rng)

    def body(s, _):
      s = env.step(s, controllers.wheel_roll_action(jnp, s.obs))
      return s, (s.pipeline_state.site_xpos[env.axle_site_id], controllers.leg_angles(jnp, s.obs)[0])

    return jax.lax.scan(body, s, None, length=int(seconds / env.dt))[1]

  centre, pitch = map(np.asarray, jax.jit(run)(jax.random.PRNGKey(0)))
  centre, pitch = centre[int(settle_s / env.dt) :], np.unwrap(pitch[int(settle_s / env.dt) :])
  p = rolling.WheelParams(length_m=c.ARC_RADIUS_M)
  phase = np.mod(pitch, 2 * p.alpha) / (2 * p.alpha)
  edges = np.linspace(0, 1, bins + 1)
  mid = (edges[:-1] + edges[1:]) / 2
  sim = np.array(
    [
      centre[(phase >= a) & (phase < b), 2].mean() if np.any((phase >= a) & (phase < b)) else np.nan
      for a, b in zip(edges[:-1], edges[1:])
    ]
  )
  model = p.length_m * np.cos(-p.alpha + 2 * p.alpha * mid)  # spoke angle across one stance
  best = None
  for shift in range(bins):
    err = np.sqrt(np.nanmean((np.roll(sim, shift) - model) ** 2))
    if best is None or err < best[0]:
      best = (err, shift)
  return mid, np.roll(sim, best[1]), model, float(best[0])


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--episodes", type=int, default=8)
  parser.add_argument("--out", default="experiments/scripted_roll")
  parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="roll env config overrides")
  args = parser.parse_args()
  from tars3d_mjx.config import parse_assignments

  env = tars3d_mjx.make_env("roll", parse_assignments(args.set))
  metrics = evaluate.rollout_metrics(env, lambda obs: controllers.wheel_roll_action(jnp, obs), args.episodes, 10.0)
  mid, sim, model, rms = com_cycle_comparison(env)
  w = metrics["forward_speed_m_s"] / c.ARC_RADIUS_M
  p = rolling.WheelParams(length_m=c.ARC_RADIUS_M, pre_impact_rate=max(w, 1e-3))
  analytic = rolling.report(p)["derived"]
  rows = {
    "scripted speed (m/s)": metrics["forward_speed_m_s"],
    "scripted fall rate": metrics["fall_rate"],
    "scripted CoT (mechanical)": metrics["cost_of_transport"],
    "analytic CoT at the same wheel rate": analytic["cot"],
    "analytic theta'_min (rad/s)": analytic["min_rate_rad_s"],
    "scripted mean wheel rate v/l (rad/s)": w,
    "CoM height RMS vs analytic over a cycle (mm)": rms * 1e3,
  }
  for k, v in rows.items():
    print(f"{k:<46} {v:.4g}")
  with open(args.out + ".json", "w") as f:
    json.dump({"metrics": metrics, "analytic": analytic, "com_rms_m": rms, "rows": rows}, f, indent=2)
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  fig, ax = plt.subplots(figsize=(6, 3.5))
  ax.plot(mid, model * 1e3, label="analytic rimless wheel (l cos theta)")
  ax.plot(mid, sim * 1e3, "o-", ms=3, label="scripted controller, MJX (phase aligned)")
  ax.set_xlabel("wheel rotation within one spoke cycle (fraction of 2 alpha = 45 deg)")
  ax.set_ylabel("CoM (axle) height, mm")
  ax.set_title(f"TARS3D rolling: CoM over one spoke cycle (RMS {rms * 1e3:.1f} mm)")
  ax.legend(fontsize=8)
  fig.tight_layout()
  fig.savefig(args.out + ".png", dpi=120)


if __name__ == "__main__":
  main()
