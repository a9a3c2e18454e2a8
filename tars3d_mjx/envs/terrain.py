"""`terrain`: the rolling task on a random heightfield (the paper's terrain experiment).

The robot spawns at a random place on one large field, so each reset meets new ground; the
amplitude (`terrain.amplitude_m`, default +-1.0 cm) and the field's seed are config values.
Any other task moves onto rough ground with the override `scene=terrain`.
"""

from tars3d_mjx.envs.roll import Roll, roll_config


class Terrain(Roll):
  @classmethod
  def default_config(cls):
    cfg = roll_config()
    cfg.scene = "terrain"
    return cfg
