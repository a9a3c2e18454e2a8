"""`roll`: the paper's rolling prior: outer hips locked at 90 deg and an angular-velocity reward.

With L2 at 90 deg to L1 and L4 at 90 deg to L3, each side is an 8-spoke rimless wheel and the
inner hip sets the phase between the wheels. The body then turns about the axle by design, so
"upright" cannot mean a leg pointing up: here it means the axle staying horizontal
(up_proj = cosine of the axle's tilt), and "fallen" means the axle dropping below
`termination.min_axle_height_m` (the wheel collapsed onto its side) or tilting past
`termination.max_axle_tilt_deg` (tipped over sideways).
"""

import jax.numpy as jnp

from tars3d_mjx import constants as c
from tars3d_mjx import observation as obs_lib
from tars3d_mjx.envs.base import Tars3dEnv, default_config


def roll_config():
  cfg = default_config()
  cfg.task.initial_hips_rad = tuple(c.ROLL_HIPS_RAD)
  cfg.task.locked_hips = ((0, c.ROLL_OUTER_HIP_RAD), (2, c.ROLL_OUTER_HIP_RAD))
  cfg.reward.scales.spin = 0.1
  cfg.termination.min_up_proj = 0.0  # up_proj is the axle's tilt here, which max_axle_tilt_deg bounds
  return cfg


class Roll(Tars3dEnv):
  """Rolling as a double rimless wheel."""

  UP_KIND = "axle"

  @classmethod
  def default_config(cls):
    return roll_config()

  def _up_projection(self, kin):
    return obs_lib.up_projection_axle(jnp, kin.axle)
