"""Scripted curved-foot walking in the MJX `walk` env: two feedback laws over small grids.

The outer pair (L1, L4) and the inner pair (L2, L3) act as the two legs of a compass walker
(hips: q1 = phi, q2 = 0, q3 = -phi). The controller keeps which pair is in stance in its state,
reads each pair's rotation about the axle from the observation (`controllers.leg_angles`), holds
the stance pair's slides at `push` and lifts the swing pair to `-lift`, and swaps the pairs when
the swing pair is far enough ahead. The hip law is one of
  mirror:   swing angle = -stance angle + sign * lead   (swap when 2 * step apart), or
  absolute: swing angle = sign * step                   (swap within 0.03 rad of it),
  cog:      `controllers.compass_walk_action` under its first swap rule: swing angle = -stance
            angle + sign * lead, the stance frames following the stance
            angle (push * clip(sign * angle / step), retracted while the foot is ahead, extended
            once behind: the scripted roll's CoG shift), swap when sign * stance angle > step
            (`cog_fine`: a finer grid around the best `cog` settings);
`sign` picks which way of rotating is forward. Prints the inertias that limit the hip's push,
then each setting's displacement over the episode for two seeds, whether it fell, and the final
axle height.

Usage: python benchmarks/walk_feedback_grid.py [--law mirror|absolute|cog|cog_fine] [--seconds 8] [--seeds 2]
"""

import argparse
import itertools
import time

import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import constants as c, controllers
from tars3d_mjx import model as robot_model

CHUNK = 24  # settings per jitted call

GRIDS = {  # (sign, step rad, lead rad, lift m, push m)
    "mirror": list(itertools.product([1.0, -1.0], [0.1, 0.2], [0.0, 0.15], [0.006, 0.014], [0.0, 0.008])),
    "absolute": list(itertools.product([1.0, -1.0], [0.15, 0.25, 0.35], [0.0], [0.006, 0.012], [-0.004, 0.0, 0.004])),
    "cog": list(itertools.product([1.0, -1.0], [0.12, 0.2, 0.3], [0.0], [0.006, 0.012], [-0.012, 0.008, 0.012, 0.016])),
    "cog_fine": list(itertools.product([-1.0], [0.15, 0.2, 0.25], [-0.05, 0.0, 0.05], [0.004, 0.006, 0.009], [0.01, 0.012, 0.014])),
}


def walk_action(obs, stance_outer, p, law):
  sign, step, lead, lift, push = p
  if law.startswith("cog"):
    # The package's compass walk under its first swap rule (no swing-pair condition: ahead = -inf).
    return controllers.compass_walk_action(
        jnp, obs, stance_outer, controllers.CompassWalkParams(sign, step, -jnp.inf, lead, 1.0, lift, push, 0.0))
  beta = controllers.leg_angles(jnp, obs)
  b_out, b_in = 0.5 * (beta[0] + beta[3]), 0.5 * (beta[1] + beta[2])
  b_st, b_sw = jnp.where(stance_outer, b_out, b_in), jnp.where(stance_outer, b_in, b_out)
  swap = sign * (b_sw - b_st) > 2 * step if law == "mirror" else sign * b_sw > step - 0.03
  stance_outer = jnp.where(swap, ~stance_outer, stance_outer)
  b_st = jnp.where(stance_outer, b_out, b_in)
  target = -b_st + sign * lead if law == "mirror" else sign * step + 0.0 * b_st
  phi = jnp.where(stance_outer, target - b_out, b_in - target)
  hips = jnp.stack([phi, 0.0 * phi, -phi]) / c.HIP_RANGE_RAD
  outer = jnp.array([1.0, 0.0, 0.0, 1.0])
  in_stance = jnp.where(stance_outer, outer, 1 - outer)
  slide = in_stance * push - (1 - in_stance) * lift  # stance frames held at a fixed `push`
  return jnp.concatenate([hips, controllers.slide_to_action(slide)]), stance_outer


def main():
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--law", choices=tuple(GRIDS), default="mirror")
  ap.add_argument("--seconds", type=float, default=8.0)
  ap.add_argument("--seeds", type=int, default=2)
  args = ap.parse_args()
  env = tars3d_mjx.make_env("walk")
  steps = int(args.seconds / env.dt)
  pair = robot_model.inertia_about_axle(env.mj_model, ("leg_2", "leg_3"))
  whole = robot_model.inertia_about_axle(env.mj_model) + env.mj_model.body_mass.sum() * c.ARC_RADIUS_M**2
  print(f"swing pair about the axle {pair:.4f} kg m^2; whole robot about the contact {whole:.4f} kg m^2 "
        f"(ratio {pair / whole:.2f})")

  def run(rng, p):
    def body(carry, _):
      s, stance_outer, fell = carry
      a, stance_outer = walk_action(s.obs, stance_outer, p, args.law)
      s = env.step(s, a)
      return (s, stance_outer, jnp.maximum(fell, s.done)), s.pipeline_state.site_xpos[env._axle_site]
    (_, _, fell), xs = jax.lax.scan(body, (env.reset(rng), jnp.array(True), jnp.zeros(())), None, length=steps)
    return xs, fell

  grid = GRIDS[args.law]
  f = jax.jit(jax.vmap(jax.vmap(run, in_axes=(None, 0)), in_axes=(0, None)))
  t = time.time()
  # In chunks of CHUNK settings (the last padded), one compile: a single call over 81 settings x
  # 4 seeds stalled in XLA's CPU runtime (all threads idle, the result never ready).
  keys = jax.random.split(jax.random.PRNGKey(0), args.seeds)
  params = np.array(grid)
  pad = -len(params) % CHUNK
  params = np.concatenate([params, np.repeat(params[-1:], pad, 0)])
  outs = [f(keys, jnp.asarray(params[i:i + CHUNK])) for i in range(0, len(params), CHUNK)]
  xs = np.concatenate([np.asarray(o[0]) for o in outs], 1)[:, :len(grid)]
  fell = np.concatenate([np.asarray(o[1]) for o in outs], 1)[:, :len(grid)]
  print(f"{args.law}: {len(grid)} settings x {args.seeds} seeds, {args.seconds} s each, {time.time() - t:.0f} s")
  print(f"| sign | step | lead | lift mm | push mm | dx m ({args.seeds} seeds) | fell | final axle z m |")
  print("|---|---|---|---|---|---|---|---|")
  for i, (sign, step, lead, lift, push) in enumerate(grid):
    dx = xs[:, i, -1, 0] - xs[:, i, 0, 0]
    print(f"| {sign:+.0f} | {step} | {lead} | {lift * 1e3:.0f} | {push * 1e3:.0f} | "
          f"{' '.join(f'{d:+.3f}' for d in dx)} | {int(fell[:, i].sum())}/{args.seeds} | {xs[:, i, -1, 2].min():.3f} |")


if __name__ == "__main__":
  main()
