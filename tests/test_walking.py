"""The scripted curved-foot compass walk walks in the MJX `walk` env (experiments/scripted_walk.py
measures it over random starts)."""

from conftest import NUM_ENVS
import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import constants as c
from tars3d_mjx import controllers


def test_scripted_compass_walk_steps_forward(compiled_env):
  env, _, step = compiled_env("walk")  # the shared jitted step; only the start is noise-free
  quiet = tars3d_mjx.make_env("walk", {"noise.init_vel": 0.0, "noise.init_joint_rad": 0.0, "noise.init_slide_m": 0.0})
  state = jax.jit(jax.vmap(quiet.reset))(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
  p = controllers.CompassWalkParams()
  mem = controllers.compass_walk_memory(np)
  x0 = np.asarray(state.pipeline_state.site_xpos[:, env.axle_site_id])
  xs, swaps = [], np.zeros(NUM_ENVS, int)
  for _ in range(int(5.0 / env.dt)):
    action, new = controllers.compass_walk_action(np, np.asarray(state.obs), mem, p)
    swaps += new.stance_outer != mem.stance_outer
    mem = new
    state = step(state, jnp.asarray(action, jnp.float32))
    assert not np.asarray(state.done).any()
    xs.append(np.asarray(state.pipeline_state.site_xpos[:, env.axle_site_id]))
  xs = np.array(xs)
  travel = xs[-1, :, 0] - x0[:, 0]
  assert (travel > 0.3).all(), travel  # 0.152 m/s once going (experiments/scripted_walk.json)
  assert (np.abs(xs[-1, :, 1] - x0[:, 1]) < 0.1).all()  # straight ahead
  # A compass gait, not a shuffle: about two swaps a second ...
  assert (swaps >= 5).all() and (swaps <= 12).all(), swaps
  # ... each step the rocker's (R + extension) x 2 x swap angle = 84.5 mm, within 15 %.
  per_step = travel / swaps
  assert (np.abs(per_step / ((c.ARC_RADIUS_M + p.extend) * 2 * p.swap_angle) - 1) < 0.15).all(), per_step
