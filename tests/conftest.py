"""Shared fixtures: each env and each jitted function is built once per test session."""

import functools

import jax
import pytest

import tars3d_mjx

NUM_ENVS = 4


@functools.lru_cache(maxsize=None)
def compiled(name: str):
  """(env, jit(vmap(reset)), jit(vmap(step))) for env `name` with default config."""
  env = tars3d_mjx.make_env(name)
  return env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


@pytest.fixture(scope="session")
def compiled_env():
  return compiled
