"""Env registry: `make_env(name, overrides)` and `ENV_NAMES`."""

from __future__ import annotations

from tars3d_mjx import constants as c
from tars3d_mjx.envs.base import Tars3dEnv
from tars3d_mjx.envs.roll import Roll
from tars3d_mjx.envs.terrain import Terrain
from tars3d_mjx.envs.transform import Transform
from tars3d_mjx.envs.walk import Walk

_REGISTRY = {"walk": Walk, "roll": Roll, "terrain": Terrain, "transform": Transform}
ENV_NAMES = tuple(_REGISTRY)
assert ENV_NAMES == c.TASKS, (ENV_NAMES, c.TASKS)  # the CLI's list of tasks, kept free of jax


def env_class(name: str) -> type[Tars3dEnv]:
  if name not in _REGISTRY:
    raise ValueError(f"unknown env {name!r}; valid env names: {', '.join(ENV_NAMES)}")
  return _REGISTRY[name]


def default_config(name: str):
  """The default config of env `name` (a fresh ConfigDict)."""
  return env_class(name).default_config()


def make_env(name: str, overrides: dict | None = None, config=None) -> Tars3dEnv:
  """Build env `name`, with dotted-key `overrides` (e.g. {'reward.scales.heading': 0.5})."""
  return env_class(name)(config=config, overrides=overrides)
