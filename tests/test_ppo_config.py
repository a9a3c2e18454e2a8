"""PPO config sizes, the checks before compiling, and the mapping onto Brax's `ppo.train`."""

import inspect

import pytest

from tars3d_mjx import ppo_config


def test_sizes_and_a_bad_size():
  full, small, tiny = (ppo_config.ppo_config("roll", s) for s in ("full", "small", "tiny"))
  assert (full.num_envs, full.batch_size, full.policy_layers) == (8192, 1024, (400, 200, 100))
  walk = ppo_config.ppo_config("walk", "full")
  assert (walk.num_envs, walk.batch_size) == (2048, 256)
  assert (small.num_envs, small.policy_layers) == (256, (200, 100, 50))
  # small: one 20-step unroll of every env per update, in 4 minibatches of 64 envs.
  assert small.batch_size * small.num_minibatches == small.num_envs
  assert tiny.num_envs == 8 and tiny.num_timesteps < 1000
  for cfg in (full, small, tiny):
    ppo_config.check_batch(cfg)
  with pytest.raises(ValueError, match=r"unknown config size 'huge'; valid sizes: full, small, tiny"):
    ppo_config.ppo_config("roll", "huge")
  assert ppo_config.default_size("cpu") == "small" and ppo_config.default_size("gpu") == "full"


@pytest.mark.parametrize("key", ["num_envs", "num_timesteps", "batch_size"])
def test_zero_counts_fail_before_compiling(key):
  cfg = ppo_config.ppo_config("roll", "tiny")
  cfg[key] = 0
  with pytest.raises(ValueError, match=rf"{key} = 0 must be at least 1"):
    ppo_config.check_batch(cfg)


def test_train_kwargs_are_brax_ppo_train_arguments():
  from brax.training.agents.ppo import train as ppo_train

  kwargs = ppo_config.ppo_train_kwargs(ppo_config.ppo_config("walk", "full"))
  accepted = set(inspect.signature(ppo_train.train).parameters)
  assert set(kwargs) <= accepted, set(kwargs) - accepted
  assert kwargs["discounting"] == 0.99 and kwargs["max_devices_per_host"] is None


def test_steps_per_epoch_is_whole_updates():
  cfg = ppo_config.ppo_config("roll", "small")
  per_update = cfg.batch_size * cfg.unroll_length * cfg.num_minibatches  # 64 * 20 * 4 = 5120
  epoch = ppo_config.steps_per_epoch(cfg)
  assert epoch % per_update == 0 and epoch * (cfg.num_evals - 1) >= cfg.num_timesteps
  assert epoch == 196 * 5120  # ceil(4e6 / 4 / 5120) updates per epoch
