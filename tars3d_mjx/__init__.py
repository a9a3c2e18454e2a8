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

FAST_CPU_COMPILE_ENV = "TARS3D_FAST_CPU_COMPILE"  # "0": keep XLA's default CPU code generation
_LEGACY_CPU_EMITTERS = "--xla_cpu_use_fusion_emitters=false"
_LEGACY_CPU_EMITTERS_JAXLIB = {(0, 10)}  # jaxlib releases whose XLA is known to have the flag


def _fast_cpu_compile():
  """XLA's CPU backend with its older fusion code generation instead of the MLIR fusion emitters,
  on which MJX's programs spend most of a compilation in LLVM: the small config starts in two
  thirds of the time and trains faster, the bare physics step runs about 10 % slower
  (benchmarks/RESULTS.md, "CPU compilation"). Set in XLA_FLAGS before jax starts its backends
  (importing jax does not), only for the jaxlib releases whose XLA has the flag (XLA aborts on a
  flag it does not know), never over an XLA_FLAGS that already sets it;
  TARS3D_FAST_CPU_COMPILE=0 leaves XLA_FLAGS alone. GPU programs are not affected."""
  if _os.environ.get(FAST_CPU_COMPILE_ENV, "1").strip().lower() in ("0", "false", "off", "no"):
    return
  flags = _os.environ.get("XLA_FLAGS", "")
  if "xla_cpu_use_fusion_emitters" in flags:
    return
  from importlib import metadata

  try:
    release = tuple(int(p) for p in metadata.version("jaxlib").split(".")[:2])
  except (metadata.PackageNotFoundError, ValueError):
    return  # no jaxlib (the robot side) or a version string this cannot read
  if release in _LEGACY_CPU_EMITTERS_JAXLIB:
    _os.environ["XLA_FLAGS"] = f"{flags} {_LEGACY_CPU_EMITTERS}".strip()


_fast_cpu_compile()


def __getattr__(name):
  if name in __all__:
    from tars3d_mjx import envs

    return getattr(envs, name)
  raise AttributeError(f"module 'tars3d_mjx' has no attribute {name!r}")
