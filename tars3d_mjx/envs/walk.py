"""`walk`: bipedal walking toward a far target, the paper's base RL setup (IsaacLab reward)."""

from tars3d_mjx.envs.base import Tars3dEnv, default_config

# Progress toward the target counts only up to this speed. Uncapped, walk policies traded footing
# for speed (0.42 m/s with 9 of 64 starts falling); at 0.25 m/s the shipped walk policy walks at
# 0.36 m/s with no falls in 64 starts (policies/walk.md).
WALK_TARGET_SPEED_M_S = 0.25


class Walk(Tars3dEnv):
  """All hips free; starts standing as a block; upright = mean leg axis near vertical."""

  @classmethod
  def default_config(cls):
    cfg = default_config()
    cfg.reward.target_speed_m_s = WALK_TARGET_SPEED_M_S
    return cfg
