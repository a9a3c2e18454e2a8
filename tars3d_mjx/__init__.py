"""TARS3D on MuJoCo MJX: robot model, walk / roll / terrain envs, training, export, runtime."""

from tars3d_mjx.envs import ENV_NAMES, default_config, make_env

__all__ = ["ENV_NAMES", "default_config", "make_env"]
