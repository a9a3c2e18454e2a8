"""The README's picture: the shipped walk and roll policies in MJX, three moments of each.

Each policy runs from the env's deterministic start (no reset noise) through the numpy
`Policy` the robot uses; the frames come from MuJoCo's renderer (MUJOCO_GL=egl or osmesa).

Usage: MUJOCO_GL=osmesa python docs/make_picture.py [--out docs/tars3d.png]
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
MOMENTS_S = (1.0, 2.5, 4.0)


def qpos_trace(task: str, policy_path: pathlib.Path, seconds: float):
  """(the env's MjModel, qpos [steps + 1, nq]) of one episode of the policy file in the task's env."""
  import jax

  import tars3d_mjx
  from tars3d_mjx.runtime import Policy

  env = tars3d_mjx.make_env(task, {"noise.init_vel": 0.0, "noise.init_joint_rad": 0.0, "noise.init_slide_m": 0.0})
  policy = Policy.load(policy_path)
  step = jax.jit(env.step)
  state = jax.jit(env.reset)(jax.random.PRNGKey(0))
  trace = [np.asarray(state.pipeline_state.qpos)]
  for _ in range(int(round(seconds / env.dt))):
    state = step(state, policy.action(np.asarray(state.obs)))
    trace.append(np.asarray(state.pipeline_state.qpos))
  return env.mj_model, np.stack(trace)


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--out", default=str(REPO / "docs" / "tars3d.png"))
  args = parser.parse_args()
  from PIL import Image

  from tars3d_mjx import video

  tiles = []
  for task in ("walk", "roll"):
    model, qpos = qpos_trace(task, REPO / "policies" / f"{task}.npz", max(MOMENTS_S) + 0.1)
    picks = qpos[[int(round(t / 0.01)) for t in MOMENTS_S]]
    tiles += video.render_frames(model, picks, width=320, height=240, every=1)
  height, width = tiles[0].shape[:2]
  sheet = Image.new("RGB", (width * len(tiles), height))
  for i, tile in enumerate(tiles):
    sheet.paste(Image.fromarray(tile), (i * width, 0))
  out = pathlib.Path(args.out)
  tmp = out.with_suffix(".tmp.png")
  sheet.save(tmp)
  tmp.replace(out)
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
