"""`walk`: bipedal walking toward a far target, the paper's base RL setup (IsaacLab reward)."""

from tars3d_mjx.envs.base import Tars3dEnv


class Walk(Tars3dEnv):
  """All hips free; starts standing as a block; upright = mean leg axis near vertical."""
