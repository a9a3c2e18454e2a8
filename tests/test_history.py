"""The observation history (`obs.history_steps`): one stacking rule in the env, the policy file
and the robot runtime."""

import dataclasses
import pathlib

from conftest import NUM_ENVS, compiled, privileged_policy
import jax
import numpy as np
import pytest

import tars3d_mjx
from tars3d_mjx import export, ppo_config, randomize, training
from tars3d_mjx import observation as obs_lib
from tars3d_mjx.runtime import Policy, PolicyFileError, loop

REPO = pathlib.Path(__file__).resolve().parents[1]
F = obs_lib.OBS_SIZE


def test_stack_history_puts_the_newest_frame_first_and_starts_from_copies():
  a, b, c = (np.full(3, v) for v in (1.0, 2.0, 3.0))
  first = obs_lib.stack_history(np, a, None, 2)
  np.testing.assert_array_equal(first, np.r_[a, a, a])
  second = obs_lib.stack_history(np, b, first, 2)
  np.testing.assert_array_equal(obs_lib.stack_history(np, c, second, 2), np.r_[c, b, a])
  assert obs_lib.stack_history(np, a, first, 0) is a
  for bad in (-1, 1.5, True):
    with pytest.raises(ValueError, match=f"obs.history_steps = {bad!r} must be a whole number >= 0"):
      obs_lib.check_history_steps(bad)
  with pytest.raises(ValueError, match="obs.history_steps = -2"):
    tars3d_mjx.make_env("roll", overrides={"obs.history_steps": -2})


def test_the_env_stacks_its_own_frames_and_its_newest_is_the_single_frame_env_s():
  env = tars3d_mjx.make_env("roll", overrides={"obs.history_steps": 2})
  assert env.observation_size == env.policy_observation_size == 3 * F
  assert env.task_spec.obs_history_steps == 2
  nominal, reset0, step0 = compiled("roll")
  reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
  keys = jax.random.split(jax.random.PRNGKey(4), NUM_ENVS)
  state, state0 = reset(keys), reset0(keys)
  obs = np.asarray(state.obs)
  np.testing.assert_array_equal(obs, np.tile(obs[:, :F], 3))  # an episode starts from copies
  np.testing.assert_allclose(obs[:, :F], np.asarray(state0.obs), atol=1e-5)
  actions = jax.random.uniform(jax.random.PRNGKey(5), (3, NUM_ENVS, 7), minval=-1, maxval=1)
  frames = [obs[:, :F]]
  for a in actions:
    state, state0 = step(state, a), step0(state0, a)
    obs = np.asarray(state.obs)
    frames.insert(0, obs[:, :F])
    np.testing.assert_array_equal(obs, np.concatenate((frames + frames[-1:] * 2)[:3], axis=-1))
    np.testing.assert_allclose(obs[:, :F], np.asarray(state0.obs), atol=1e-4)
  # A fresh start (Brax's auto-reset puts the reset's state and observation back) stacks on the
  # reset's frames alone: nothing of the episode before reaches into the new one.
  fresh = reset(keys)
  again = step(state.replace(pipeline_state=fresh.pipeline_state, obs=fresh.obs), actions[0])
  once = step(fresh, actions[0])
  np.testing.assert_array_equal(np.asarray(again.obs), np.asarray(once.obs))
  np.testing.assert_array_equal(np.asarray(again.obs)[:, F:], np.tile(np.asarray(fresh.obs)[:, :F], 2))


def test_the_runtime_loop_stacks_as_the_env_does():
  from tars3d_mjx.runtime.sim import SimBackend

  spec = dataclasses.replace(Policy.load(REPO / "policies" / "roll_cpu.npz").spec, obs_history_steps=3)
  seen = []

  def policy(obs):
    seen.append(np.array(obs))
    return np.full(7, 0.3)

  loop.run(policy, SimBackend(initial_joints=np.where(spec.locked_mask, spec.locked_value, 0.0)), spec, 0.1)
  assert len(seen) == 10 and all(o.shape == (4 * F,) for o in seen)
  np.testing.assert_array_equal(seen[0], np.tile(seen[0][:F], 4))
  for before, now in zip(seen, seen[1:]):
    np.testing.assert_array_equal(now[F:], before[: 3 * F])
  assert not np.array_equal(seen[-1][:F], seen[-1][F : 2 * F])  # the frames are the loop's, not copies


def test_a_policy_file_keeps_its_history_and_a_start_must_see_the_same(tmp_path):
  from brax.training.agents.ppo import networks as ppo_networks

  env = tars3d_mjx.make_env("roll", overrides={"randomize.enabled": True, "obs.history_steps": 2})
  # The critic sees the clean current frame and the drawn physics, no history.
  assert env.observation_size == {"state": (3 * F,), "privileged_state": (F + randomize.PRIVILEGED_SIZE,)}
  cfg = ppo_config.ppo_config("roll", "tiny")
  network, params, key, rng = privileged_policy(env, cfg)
  path = tmp_path / "policy.npz"
  np.savez(path, **export.export_arrays(env, params, checksum="test"))
  policy = Policy.load(path)
  assert policy.spec.obs_history_steps == 2 and policy.obs_mean.shape == (3 * F,)
  obs = rng.normal(size=(8, 3 * F)).astype(np.float32)
  privileged = rng.normal(size=(8,) + env.observation_size["privileged_state"]).astype(np.float32)
  theirs = ppo_networks.make_inference_fn(network)(params, deterministic=True)(
    {"state": obs, "privileged_state": privileged}, key
  )[0]
  np.testing.assert_allclose(policy.action(obs), np.asarray(theirs), atol=1e-5)
  # A file whose history does not match its network's inputs is refused with both sizes.
  data = dict(np.load(path))
  wrong = tmp_path / "wrong.npz"
  np.savez(wrong, **{**data, "obs_history_steps": np.array(1)})
  with pytest.raises(PolicyFileError, match=rf"obs_size = {3 * F}; the runtime builds {2 * F} observations \(2 frame"):
    Policy.load(wrong)
  # Files exported before the history existed have none.
  assert Policy.load(REPO / "policies" / "roll_robust.npz").spec.obs_history_steps == 0
  with pytest.raises(ValueError, match="sees 0 earlier observation.*the env 2 \\(obs.history_steps\\)"):
    training.init_from_policy_file(REPO / "policies" / "roll_robust.npz", env, ppo_config.ppo_config("roll", "tiny"))
  from tars3d_mjx import evaluate

  with pytest.raises(ValueError, match="sees 0 earlier observation.*the env 2 \\(--set obs.history_steps=0\\)"):
    evaluate.exported_policy(REPO / "policies" / "roll_robust.npz", env)
