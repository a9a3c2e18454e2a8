"""TARS3D on MuJoCo MJX: robot model, walk / roll / terrain envs, training, export, runtime.

The env registry is imported lazily so that `tars3d_mjx.runtime` (the robot side) loads
without jax.
"""

import os as _os

__all__ = ["ENV_NAMES", "default_config", "make_env"]


def _import_mujoco_with_gl_backend():
  """MuJoCo loads the OpenGL backend named by MUJOCO_GL when it is imported, and fails there
  with an opaque PyOpenGL error when that library is missing: say what is wrong instead."""
  backend = _os.environ.get("MUJOCO_GL")
  if not backend:
    return
  try:
    import mujoco  # noqa: F401
  except ModuleNotFoundError:
    return  # a robot-side install without MuJoCo: nothing to render with anyway
  except Exception as e:
    raise ImportError(
      f"MuJoCo could not load its OpenGL backend MUJOCO_GL={backend} ({type(e).__name__}: {e}). "
      "Install that library (osmesa: libosmesa6; egl: libegl1 and an NVIDIA driver), choose another "
      "(MUJOCO_GL=egl|osmesa|glfw), or unset MUJOCO_GL when not rendering (e.g. evaluate without --video)."
    ) from e


_import_mujoco_with_gl_backend()


def __getattr__(name):
  if name in __all__:
    from tars3d_mjx import envs

    return getattr(envs, name)
  raise AttributeError(f"module 'tars3d_mjx' has no attribute {name!r}")
