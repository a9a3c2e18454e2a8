"""What a trained policy's gait is: one deterministic episode from a run directory, summarised.

Prints, until the episode's first fall or its end: the distance, the net turns about the axle
(rolling: many; walking: ~0), the range of the IMU leg's pitch about the axle, each hip's and
each foot frame's range, and the axle height's range: it tells a `walk` policy that rolls end
over end from one that walks.

Usage: python experiments/replay_gait.py RUN_DIR [--seconds 10] [--seed 0] [--skip 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

from tars3d_mjx import evaluate
from tars3d_mjx.observation import base_pitch


def replay(run_dir, seconds: float = 10.0, seed: int = 0, skip_s: float = 0.0) -> dict:
  env, policy, step = evaluate.load_policy(run_dir)

  def run(rng):
    s = env.reset(rng)

    def body(s, _):
      s = env.step(s, policy(s.obs))
      d = s.pipeline_state
      return s, (d.site_xpos[env.axle_site_id], base_pitch(jnp, s.obs), d.qpos[env.qpos_index], s.done)

    return base_pitch(jnp, s.obs), jax.lax.scan(body, s, None, length=int(round(seconds / env.dt)))[1]

  pitch0, (centre, pitch, joints, done) = jax.jit(run)(jax.random.PRNGKey(seed))
  centre, pitch, joints, done = map(np.asarray, (centre, pitch, joints, done))
  end = int(np.argmax(done)) + 1 if done.any() else len(done)  # steps up to and with the fall
  first = min(int(round(skip_s / env.dt)), end - 1)
  pitch = np.concatenate([[float(pitch0)], pitch])
  turns = float(evaluate.axle_turns(pitch[: end + 1, None], np.ones((end, 1)))[0])
  unwrapped = np.unwrap(pitch[1 : end + 1])[first:]
  hips, slides = np.degrees(joints[first:end, :3]), 1e3 * joints[first:end, 3:]
  return {
    "run": str(run_dir),
    "step": step,
    "seconds": end * env.dt,
    "fell": bool(done.any()),
    "distance_m": float(centre[end - 1, 0] - centre[0, 0]),
    "axle_turns": turns,
    "pitch_deg": [float(np.degrees(unwrapped.min())), float(np.degrees(unwrapped.max()))],
    "hips_deg": [[float(a), float(b)] for a, b in zip(hips.min(0), hips.max(0))],
    "slides_mm": [[float(a), float(b)] for a, b in zip(slides.min(0), slides.max(0))],
    "axle_height_mm": [float(1e3 * centre[first:end, 2].min()), float(1e3 * centre[first:end, 2].max())],
  }


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("run_dir")
  parser.add_argument("--seconds", type=float, default=10.0)
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--skip", type=float, default=0.0, help="seconds left out of the ranges (the start)")
  parser.add_argument("--json")
  args = parser.parse_args(argv)
  r = replay(args.run_dir, args.seconds, args.seed, args.skip)
  rng = lambda v, f="{:.0f}": f"{f.format(v[0])} ... {f.format(v[1])}"
  print(
    f"{r['run']} (step {r['step']:,}): {r['seconds']:.2f} s{' until it fell' if r['fell'] else ''}, "
    f"{r['distance_m']:+.3f} m, {r['axle_turns']:+.2f} turns about the axle"
  )
  print(f"  IMU pitch {rng(r['pitch_deg'])} deg, axle height {rng(r['axle_height_mm'])} mm")
  print(
    "  hips deg "
    + ", ".join(rng(v) for v in r["hips_deg"])
    + "; slides mm "
    + ", ".join(rng(v) for v in r["slides_mm"])
  )
  if args.json:
    from tars3d_mjx.io import atomic_write_text

    atomic_write_text(args.json, json.dumps(r, indent=2))


if __name__ == "__main__":
  main()
