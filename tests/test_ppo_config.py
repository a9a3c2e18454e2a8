"""PPO config sizes, the checks before compiling, and the mapping onto Brax's `ppo.train`."""

import inspect

import pytest

from tars3d_mjx import ppo_config


def test_sizes_and_a_bad_size():
  full, small, tiny = (ppo_config.ppo_config("roll", s) for s in ("full", "small", "tiny"))
  assert (full.num_envs, full.batch_size, full.policy_layers) == (8192, 1024, (400, 200, 100))
  walk = ppo_config.ppo_config("walk", "full")
  assert (walk.num_envs, walk.batch_size) == (2048, 256)
  # The full roll's adaptive learning rate aims at twice the others' KL per update.
  assert (full.desired_kl, walk.desired_kl, small.desired_kl) == (0.02, 0.01, 0.01)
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


@pytest.mark.parametrize("hold_policy", [False, True])
def test_each_network_initialises_in_one_program_with_flaxs_parameters(hold_policy):
  """Brax initialises the networks outside any jit, where Flax's initialisers run op by op (an
  XLA program each, about 30 for the tiny MLPs); the factory's networks init as one jitted
  program each, to the parameters Flax's own init gives."""
  from brax.training.agents.ppo import networks as ppo_networks
  import flax.linen as nn
  import jax
  import numpy as np

  cfg = ppo_config.ppo_config("roll", "tiny")
  obs = {"state": (35,), "privileged_state": (44,)}
  nets = ppo_config.make_network_factory(cfg, privileged_critic=True, hold_policy=hold_policy)(obs, 8)
  flax_nets = ppo_networks.make_ppo_networks(
    obs,
    8,
    policy_hidden_layer_sizes=tuple(cfg.policy_layers),
    value_hidden_layer_sizes=tuple(cfg.value_layers),
    activation=nn.elu,
    policy_obs_key="state",
    value_obs_key="privileged_state",
  )
  key = jax.random.PRNGKey(4)
  for net in (nets.policy_network, nets.value_network):
    assert hasattr(net.init, "lower"), "the init is not jitted: Brax would run it op by op"
    net.init.lower(key).compile()  # the whole init, one program
  ours = (nets.policy_network.init(key), nets.value_network.init(key))
  theirs = (flax_nets.policy_network.init(key), flax_nets.value_network.init(key))
  assert jax.tree_util.tree_structure(ours) == jax.tree_util.tree_structure(theirs)
  for a, b in zip(jax.tree_util.tree_leaves(ours), jax.tree_util.tree_leaves(theirs)):
    np.testing.assert_array_equal(a, b)
