"""The contact model can roll: the scripted rimless-wheel pattern travels >= 0.5 m in 10 s."""

import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import controllers


def test_scripted_pattern_rolls_half_a_metre_in_ten_seconds():
  env = tars3d_mjx.make_env("roll", {"noise.init_vel": 0.0, "noise.init_joint_rad": 0.0,
                                     "noise.init_slide_m": 0.0})

  def rollout(rng):
    state = env.reset(rng)

    def body(s, _):
      s = env.step(s, controllers.wheel_roll_action(jnp, s.obs))
      return s, (s.pipeline_state.site_xpos[env._axle_site], s.done)
    return jax.lax.scan(body, state, None, length=int(10.0 / env.dt))[1]

  centre, done = jax.jit(rollout)(jax.random.PRNGKey(0))
  centre = np.asarray(centre)
  assert not np.asarray(done).any()
  assert centre[-1, 0] - centre[0, 0] >= 0.5
  assert abs(centre[-1, 1]) < 0.25  # it rolled forward, not sideways
