"""The robot side: numpy-only policy, safety layer (no jax import needed here)."""

from tars3d_mjx.runtime.policy import Policy, PolicyFileError

__all__ = ["Policy", "PolicyFileError"]
