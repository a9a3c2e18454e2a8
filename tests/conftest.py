"""Shared fixtures: each env and each jitted function is built once per test session."""

import functools
import os
import tempfile

import jax
import pytest

import tars3d_mjx
from tars3d_mjx import compat

_SESSION_CACHE = "TARS3D_TEST_SESSION_CACHE"

# One persistent compilation cache for the session, this process and the processes it starts
# (pytest-xdist's workers, the killed training run, the CLI, the notebook's kernel): a program
# compiled once loads in the others. A fresh folder each session, so a test never passes on a
# program compiled by older code; xdist's workers take the folder their controller made.
if not (os.environ.get("PYTEST_XDIST_WORKER") and os.environ.get(_SESSION_CACHE)):
  os.environ[_SESSION_CACHE] = tempfile.mkdtemp(prefix="tars3d-test-jax-cache-")
os.environ[compat.CACHE_ENV] = os.environ[_SESSION_CACHE]
compat.enable_compilation_cache(os.environ[compat.CACHE_ENV])

NUM_ENVS = 4
TINY_RUN_PPO = {"num_evals": 4, "num_timesteps": 480}  # 3 epochs of 160 steps


@functools.lru_cache(maxsize=None)
def compiled(name: str):
  """(env, jit(vmap(reset)), jit(vmap(step))) for env `name` with default config."""
  env = tars3d_mjx.make_env(name)
  return env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


@pytest.fixture(scope="session")
def compiled_env():
  return compiled


@pytest.fixture(scope="session")
def tiny_roll_run(tmp_path_factory):
  """A `roll` run of the tiny config (it compiles and runs; it does not learn), trained once per
  test session: the source for export, evaluation, timing and --init-from tests. Three epochs
  of the tiny config's 160 steps: the third shows that nothing compiles after the second."""
  from tars3d_mjx import training

  run_dir = tmp_path_factory.mktemp("runs") / "tiny_roll"
  training.train("roll", run_dir, ppo_overrides=TINY_RUN_PPO, size="tiny", progress=False)
  return run_dir


@pytest.hookimpl(tryfirst=True)  # before xdist's own hook reads the groups
def pytest_collection_modifyitems(config, items):
  """Under pytest-xdist (`--dist loadgroup`), the tests of the session's tiny run share one
  worker, which trains it once."""
  for item in items:
    if "tiny_roll_run" in getattr(item, "fixturenames", ()):
      item.add_marker(pytest.mark.xdist_group("tiny_run"))


def privileged_policy(env, cfg, seed: int = 5):
  """(network, (normaliser, policy, value) params, key, numpy rng) of a freshly initialised
  asymmetric actor-critic for a randomized `env`, its normaliser fed one batch of noise."""
  from brax.training.acme import running_statistics
  import numpy as np

  from tars3d_mjx import ppo_config

  network = ppo_config.make_network_factory(cfg, privileged_critic=True)(
    env.observation_size, env.action_size, preprocess_observations_fn=running_statistics.normalize
  )
  key = jax.random.PRNGKey(seed)
  shapes = {k: jax.ShapeDtypeStruct(v, np.float32) for k, v in env.observation_size.items()}
  rng = np.random.default_rng(2)
  batch = {k: rng.normal(1.0, 2.0, (64,) + v).astype(np.float32) for k, v in env.observation_size.items()}
  stats = running_statistics.update(running_statistics.init_state(shapes), batch)
  return network, (stats, network.policy_network.init(key), network.value_network.init(key)), key, rng
