"""The paper's CoM comparison: analytic rimless wheel vs scripted controller vs learned policy.

For each gait in the MJX `roll` env (one deterministic 10 s episode, the first 3 s dropped),
the axle (CoM) height and its forward travel since the start of the current spoke cycle are
binned by the wheel's rotation within one spoke cycle (2 alpha = 45 deg). The analytic model's
are l cos(theta) and l (sin(theta) + sin(alpha)) for theta in [-alpha, alpha]. Each sim curve is
phase-shifted to best match the analytic height; RMS differences are over the cycle.
Writes a PNG and JSON, prints a table.

Usage: python experiments/com_comparison.py [--run-dir runs/roll] [--out experiments/com_comparison]
"""

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import constants as c
from tars3d_mjx import controllers
from tars3d_mjx.analytic import rolling

BINS = 48


def record(env, policy, seconds=10.0):
  def run(rng):
    s = env.reset(rng)

    def body(s, _):
      s = env.step(s, policy(s.obs))
      return s, (s.pipeline_state.site_xpos[env.axle_site_id], controllers.leg_angles(jnp, s.obs)[0], s.done)

    return jax.lax.scan(body, s, None, length=int(seconds / env.dt))[1]

  return map(np.asarray, jax.jit(run)(jax.random.PRNGKey(0)))


def cycle_samples(env, policy, settle_s=3.0):
  """(wheel turn since the first sample [n] rad, axle x [n], axle z [n], speed, fell at s | None)."""
  centre, pitch, done = record(env, policy)
  end = int(np.argmax(done)) if done.any() else len(done)  # a gait that falls counts until then
  k = int(settle_s / env.dt)
  if end - k < int(2.0 / env.dt):
    raise RuntimeError(f"the gait fell at t = {end * env.dt:.2f} s, too early to measure a cycle")
  centre, pitch = centre[k:end], np.unwrap(pitch[k:end])
  direction = np.sign(pitch[-1] - pitch[0]) or 1.0  # forward rolling turns the legs one way
  speed = (centre[-1, 0] - centre[0, 0]) / (len(centre) * env.dt)
  return (
    (pitch - pitch[0]) * direction,
    centre[:, 0],
    centre[:, 2],
    float(speed),
    (end * env.dt if done.any() else None),
  )


def bin_cycle(turn, x, z, offset):
  """Height and forward travel since the cycle's start, binned by phase in [0, 1), with the
  cycle boundaries moved by `offset` (a fraction of a cycle)."""
  alpha = rolling.WheelParams().alpha
  cycle, phase = np.divmod(turn / (2 * alpha) + offset, 1.0)
  first = {n: x[np.argmax(cycle == n)] for n in np.unique(cycle)}
  travel = x - np.array([first[n] for n in cycle])
  idx = np.clip((phase * BINS).astype(int), 0, BINS - 1)
  full = [n for n in np.unique(cycle) if np.ptp(phase[cycle == n]) > 0.9]  # whole cycles only
  keep = np.isin(cycle, full)
  mean = lambda v, b: v[keep & (idx == b)].mean() if np.any(keep & (idx == b)) else np.nan
  return np.array([mean(z, b) for b in range(BINS)]), np.array([mean(travel, b) for b in range(BINS)])


def analytic_curves(length_m):
  alpha = rolling.WheelParams().alpha
  mid = (np.arange(BINS) + 0.5) / BINS
  theta = -alpha + 2 * alpha * mid
  return mid, length_m * np.cos(theta), length_m * (np.sin(theta) + np.sin(alpha))


def align(turn, x, z, model_h, model_x):
  """Phase-align on the height, then bin the travel with the same cycle boundaries."""
  best = None
  for shift in range(BINS):
    h, _ = bin_cycle(turn, x, z, shift / BINS)
    err = np.sqrt(np.nanmean((h - model_h) ** 2))
    if best is None or err < best[0]:
      best = (err, shift)
  h, trav = bin_cycle(turn, x, z, best[1] / BINS)
  return h, trav, float(best[0]), float(np.sqrt(np.nanmean((trav - model_x) ** 2)))


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--run-dir", help="a trained `roll` run (its latest checkpoint)")
  parser.add_argument("--out", default="experiments/com_comparison")
  args = parser.parse_args()
  env = tars3d_mjx.make_env("roll")
  gaits = {"scripted controller": (env, lambda o: controllers.wheel_roll_action(jnp, o))}
  if args.run_dir:
    from tars3d_mjx import evaluate

    learned_env, policy, step = evaluate.load_policy(args.run_dir)
    gaits[f"learned policy ({step:,} steps)"] = (learned_env, lambda o: policy(o[None])[0])
  mid, model_h, model_x = analytic_curves(c.ARC_RADIUS_M)
  results = {}
  for name, (e, pol) in gaits.items():
    turn, xs, zs, v, fell = cycle_samples(e, pol)
    h, x, rms_h, rms_x = align(turn, xs, zs, model_h, model_x)
    results[name] = {
      "height_m": h.tolist(),
      "travel_m": x.tolist(),
      "speed_m_s": v,
      "fell_at_s": fell,
      "height_rms_m": rms_h,
      "travel_rms_m": rms_x,
    }
  print("| gait | speed m/s | fell at | CoM height RMS vs analytic (mm) | forward travel RMS (mm) |")
  print("| --- | ---: | ---: | ---: | ---: |")
  for name, r in results.items():
    fell = f"{r['fell_at_s']:.1f} s" if r["fell_at_s"] else "no fall"
    print(f"| {name} | {r['speed_m_s']:.3f} | {fell} | {r['height_rms_m'] * 1e3:.2f} | {r['travel_rms_m'] * 1e3:.2f} |")
  from tars3d_mjx.io import atomic_write_text

  atomic_write_text(
    args.out + ".json",
    json.dumps(
      {
        "phase": mid.tolist(),
        "analytic_height_m": model_h.tolist(),
        "analytic_travel_m": model_x.tolist(),
        "gaits": results,
      },
      indent=2,
    ),
  )
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
  axes[0].plot(mid, model_h * 1e3, "k-", lw=2, label="analytic rimless wheel")
  axes[1].plot(mid, model_x * 1e3, "k-", lw=2, label="analytic rimless wheel")
  for name, r in results.items():
    axes[0].plot(mid, np.array(r["height_m"]) * 1e3, "o-", ms=3, label=f"{name} (RMS {r['height_rms_m'] * 1e3:.1f} mm)")
    axes[1].plot(mid, np.array(r["travel_m"]) * 1e3, "o-", ms=3, label=f"{name} (RMS {r['travel_rms_m'] * 1e3:.1f} mm)")
  axes[0].set_ylabel("CoM (axle) height, mm")
  axes[1].set_ylabel("forward travel since cycle start, mm")
  for ax in axes:
    ax.set_xlabel("wheel rotation within one spoke cycle (fraction of 45 deg)")
    ax.legend(fontsize=7)
  fig.suptitle("TARS3D rolling: CoM over one spoke cycle, analytic vs scripted vs learned (phase aligned)")
  fig.tight_layout()
  fig.savefig(args.out + ".png", dpi=120)


if __name__ == "__main__":
  main()
