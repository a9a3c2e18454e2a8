"""Compatibility of Brax 0.14.2 with current jax.

Brax 0.14.2's PPO (`brax/training/agents/ppo/train.py`) and `brax/training/pmap.py` call
`jax.device_put_replicated`, which jax 0.10 removed (accessing it raises
`AttributeError: jax.device_put_replicated is deprecated; use jax.device_put instead`; brax
issue #671). `install()` puts back an equivalent built on `jax.device_put` with a
`NamedSharding` over the devices (jax 0.10 also dropped `PmapSharding`), and does nothing
where jax still has the function.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def device_put_replicated(x, devices):
  """Each leaf of `x` stacked len(devices) times along a new axis 0, one copy per device,
  laid out the way `jax.pmap` expects its inputs."""
  devices = list(devices)
  mesh = jax.sharding.Mesh(np.array(devices), ("replica",))
  sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("replica"))

  def put(leaf):
    leaf = jnp.asarray(leaf)
    return jax.device_put(jnp.broadcast_to(leaf[None], (len(devices),) + leaf.shape), sharding)

  return jax.tree_util.tree_map(put, x)


def has_native_device_put_replicated() -> bool:
  try:
    getattr(jax, "device_put_replicated")
  except AttributeError:
    return False
  return getattr(jax.device_put_replicated, "__module__", "") != __name__


def install() -> bool:
  """Restore `jax.device_put_replicated` if this jax lacks it; True if the shim was installed."""
  if has_native_device_put_replicated():
    return False
  jax.device_put_replicated = device_put_replicated
  return True
