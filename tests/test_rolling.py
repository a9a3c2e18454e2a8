"""The contact model can roll: the scripted rimless-wheel pattern travels >= 0.5 m in 10 s."""

import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import constants as c
from tars3d_mjx import controllers, evaluate
from tars3d_mjx.rollout import rollout


def test_scripted_pattern_rolls_half_a_metre_in_ten_seconds():
  env = tars3d_mjx.make_env("roll", {"noise.init_vel": 0.0, "noise.init_joint_rad": 0.0, "noise.init_slide_m": 0.0})

  def run(rng):
    record = lambda s: (s.pipeline_state.site_xpos[env.axle_site_id], s.done, env.kinematics(s.pipeline_state).pitch)
    policy = lambda obs: controllers.wheel_roll_action(jnp, obs)
    return rollout(env, policy, env.reset(rng), int(10.0 / env.dt), record, batched=False)[1]

  centre, done, pitch = map(np.asarray, jax.jit(run)(jax.random.PRNGKey(0)))
  assert not done.any()
  travel = centre[-1, 0] - centre[0, 0]
  assert travel >= 0.5
  assert abs(centre[-1, 1]) < 0.25  # it rolled forward, not sideways
  # `tars3d eval`'s axle_turns on this rollout: a rimless wheel advances 2 l sin(alpha) per spoke,
  # 8 spokes per turn (0.76 m; each stride also slides a little and the slides move the feet).
  turns = abs(float(evaluate.axle_turns(pitch[:, None], np.ones((len(pitch) - 1, 1)))[0]))
  per_turn = 8 * 2 * c.ARC_RADIUS_M * np.sin(np.pi / 8)
  assert 0.85 < turns * per_turn / travel < 1.15, (turns, travel)


def test_axle_turns_unwraps_and_stops_at_the_fall():
  t = np.linspace(0.0, 2 * np.pi * 3.5, 701)  # 3.5 turns forward in 700 steps
  wrapped = np.angle(np.exp(1j * t))
  pitch = np.stack([wrapped, -wrapped, 0.3 * np.sin(t)], 1)  # roller, reverse roller, walker
  counted = np.ones((700, 3))
  counted[350:, 1] = 0.0  # the second fell half way
  np.testing.assert_allclose(evaluate.axle_turns(pitch, counted), [3.5, -1.75, 0.0], atol=1e-9)
