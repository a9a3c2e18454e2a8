"""TARS3D on MuJoCo MJX: robot model, walk / roll / terrain envs, training, export, runtime.

The env registry is imported lazily so that `tars3d_mjx.runtime` (the robot side) loads
without jax.
"""

__all__ = ["ENV_NAMES", "default_config", "make_env"]


def __getattr__(name):
  if name in __all__:
    from tars3d_mjx import envs
    return getattr(envs, name)
  raise AttributeError(f"module 'tars3d_mjx' has no attribute {name!r}")
