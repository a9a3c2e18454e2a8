"""The grid that chose the scripted rolling pattern's defaults (tars3d_mjx/controllers.py):
every combination rolls 10 s in one vmapped MJX run from the deterministic start. Prints a
table of distance and falls.

Usage: python experiments/roll_pattern_grid.py
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import controllers

# phase (rad), stance_sin, carry_sin, shift (m)
GRID = list(itertools.product([0.0], [0.45, 0.5, 0.55, 0.6], [0.85, 0.92, 0.97], [0.012, 0.015]))


def main():
  env = tars3d_mjx.make_env("roll", {"noise.init_vel": 0.0, "noise.init_joint_rad": 0.0, "noise.init_slide_m": 0.0})

  def run(p):
    s = env.reset(jax.random.PRNGKey(0))

    def body(s, _):
      a = controllers.wheel_roll_action(jnp, s.obs, shift_m=p[3], phase_rad=p[0], stance_sin=p[1], carry_sin=p[2])
      s = env.step(s, a)
      return s, (s.pipeline_state.site_xpos[env.axle_site_id], s.done)

    return jax.lax.scan(body, s, None, length=int(10.0 / env.dt))[1]

  centre, done = map(np.asarray, jax.jit(jax.vmap(run))(jnp.array(GRID)))
  print(f"{'phase':>6} {'stance_sin':>10} {'carry_sin':>9} {'shift mm':>8} {'distance m':>10} {'falls':>5}")
  for g, x, d in zip(GRID, centre, done):
    print(f"{g[0]:>6.3f} {g[1]:>10.2f} {g[2]:>9.2f} {g[3] * 1e3:>8.0f} {x[-1, 0] - x[0, 0]:>10.2f} {int(d.sum()):>5}")


if __name__ == "__main__":
  main()
