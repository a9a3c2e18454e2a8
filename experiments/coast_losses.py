"""How fast the rolling robot loses speed (experiments/README.md, "Why the scripted roll stays
near 0.28 m/s").

C MuJoCo on the same MJCF: outer hips at 90 deg, slides centred, set rolling at 3.6 rad/s
(0.45 m/s) and left alone for 2 s; axle x printed every 0.5 s, for the inner hip at 0 and 45 deg,
for finer foot arcs, and without the servo damping. With --mjx, also the scripted pattern in
the MJX `roll` env started at 0, 2, 3.6 and 4.5 rad/s (mean speed over s 0-1, 1-2 and 4-5).

Usage: python experiments/coast_losses.py [--mjx]
"""

import argparse
import math
import pathlib
import tempfile

import mujoco
import numpy as np

from tars3d_mjx import constants as c
from tars3d_mjx import model as robot_model


def coast(m, phase=0.0, w=3.6, seconds=2.0):
  d = mujoco.MjData(m)
  hips = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in c.HIP_JOINTS]
  d.qpos[2] = c.ARC_RADIUS_M + 0.0005
  for k, q in zip(hips, (c.ROLL_OUTER_HIP_RAD, phase, c.ROLL_OUTER_HIP_RAD)):
    d.qpos[k] = q
  d.ctrl[:3] = (c.ROLL_OUTER_HIP_RAD, phase, c.ROLL_OUTER_HIP_RAD)
  d.qvel[0], d.qvel[4] = w * c.ARC_RADIUS_M, w  # rolling about the axle (y), no slip
  every = int(round(0.5 / m.opt.timestep))
  xs = []
  for i in range(int(round(seconds / m.opt.timestep))):
    mujoco.mj_step(m, d)
    if (i + 1) % every == 0:
      xs.append(d.qpos[0])
  return np.round(xs, 3)


def model_with_segments(n):
  old = c.ARC_SEGMENTS
  c.ARC_SEGMENTS = n
  try:
    folder = pathlib.Path(tempfile.mkdtemp())
    (folder / "tars3d.xml").write_text(robot_model.robot_mjcf())
    (folder / "scene.xml").write_text(pathlib.Path(c.SCENE_FLAT_XML).read_text())
    return mujoco.MjModel.from_xml_path(str(folder / "scene.xml"))
  finally:
    c.ARC_SEGMENTS = old


def scripted_from_speed():
  import jax
  import jax.numpy as jnp

  import tars3d_mjx
  from tars3d_mjx import controllers

  env = tars3d_mjx.make_env(
    "roll", overrides={"noise.init_vel": 0.0, "noise.init_joint_rad": 0.0, "noise.init_slide_m": 0.0}
  )

  def run(w):
    s = env.reset(jax.random.PRNGKey(0))
    d = s.pipeline_state
    s = s.replace(pipeline_state=d.replace(qvel=d.qvel.at[0].set(w * c.ARC_RADIUS_M).at[4].set(w)))

    def body(s, _):
      s = env.step(s, controllers.wheel_roll_action(jnp, s.obs))
      return s, s.metrics["forward_speed"]

    return jax.lax.scan(body, s, None, length=500)[1]

  f = jax.jit(run)
  for w in (0.0, 2.0, 3.6, 4.5):
    v = np.asarray(f(w))
    print(
      f"scripted from {w} rad/s: mean speed s0-1 {v[:100].mean():.3f}, s1-2 {v[100:200].mean():.3f}, s4-5 {v[400:].mean():.3f} m/s"
    )


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--mjx", action="store_true")
  args = parser.parse_args()
  print("axle x (m) at 0.5 / 1 / 1.5 / 2 s, coasting from 3.6 rad/s:")
  print("inner hip 0 deg          ", coast(robot_model.load_model("flat")))
  print("inner hip 45 deg         ", coast(robot_model.load_model("flat"), phase=math.pi / 4))
  for n in (12, 24):
    print(f"{n} arc segments          ", coast(model_with_segments(n)))
  m = robot_model.load_model("flat")
  m.dof_damping[:] = 0
  m.actuator_biasprm[:, 2] = 0  # the position actuators' velocity (damping) term
  print("no joint or servo damping", coast(m))
  if args.mjx:
    scripted_from_speed()


if __name__ == "__main__":
  main()
