"""The switch on the README: `policies/transform.npz` through walk -> roll -> walk, as a GIF.

One episode of the evaluation schedule (walk 5 s, roll 5 s, walk 5 s, roll 5 s) from the env's
deterministic start, the policy run as the robot runs it (the numpy `Policy`), on the nominal
robot; the frames from `--start` to `--end` s come from MuJoCo's renderer (MUJOCO_GL=egl or
osmesa), each captioned with the commanded mode and the mode the legs perform
(`tars3d_mjx.modes.performed`).

Usage: MUJOCO_GL=egl python docs/make_transform_gif.py [--policy policies/transform.npz] [--out docs/transform.gif]
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]


def trace(policy_path: pathlib.Path, seconds: float):
  """(the env's MjModel, qpos [steps + 1, nq], commanded mode per step, performed mode per step)."""
  import jax

  import tars3d_mjx
  from tars3d_mjx import constants as c
  from tars3d_mjx import evaluate, modes
  from tars3d_mjx.runtime import Policy

  env = tars3d_mjx.make_env(
    "transform",
    {
      "command.schedule": evaluate.TRANSFORM_SCHEDULE,
      "noise.init_vel": 0.0,
      "noise.init_joint_rad": 0.0,
      "noise.init_slide_m": 0.0,
    },
  )
  policy = Policy.load(policy_path)
  step = jax.jit(env.step)
  state = jax.jit(env.reset)(jax.random.PRNGKey(0))
  schedule = modes.parse_schedule(evaluate.TRANSFORM_SCHEDULE)
  qpos, commanded, done = [np.asarray(state.pipeline_state.qpos)], [], False
  for k in range(int(round(seconds / env.dt))):
    commanded.append(modes.MODES[modes.schedule_at(schedule, k * env.dt)])
    state = step(state, policy.action(np.asarray(state.obs)))
    qpos.append(np.asarray(state.pipeline_state.qpos))
    if bool(state.done):
      done = True
      break
  hips = np.stack(qpos)[:, np.asarray(env.qpos_index)[: len(c.HIP_JOINTS)]]
  names = {modes.WALK: "walk", modes.ROLL: "roll", modes.BETWEEN: "folding"}
  performed = [names[int(m)] for m in modes.performed(np, hips)]
  return env.mj_model, np.stack(qpos), commanded, performed, done


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--policy", default=str(REPO / "policies" / "transform.npz"))
  parser.add_argument("--out", default=str(REPO / "docs" / "transform.gif"))
  parser.add_argument("--start", type=float, default=0.0, help="first second shown")
  parser.add_argument("--end", type=float, default=20.0, help="last second shown")
  parser.add_argument("--fps", type=float, default=6.0)
  parser.add_argument("--width", type=int, default=240)
  args = parser.parse_args()
  from PIL import Image, ImageDraw

  from tars3d_mjx import video

  model, qpos, commanded, performed, fell = trace(pathlib.Path(args.policy), args.end)
  dt = 0.01
  every = max(int(round(1.0 / (args.fps * dt))), 1)
  first = int(round(args.start / dt))
  picks = list(range(first, len(qpos), every))
  frames = video.render_frames(model, qpos[picks], width=args.width, height=args.width * 3 // 4, every=1)
  images = []
  for k, frame in zip(picks, frames):
    image = Image.fromarray(frame)
    i = min(k, len(commanded) - 1)
    caption = f"t={k * dt:4.1f} s  command: {commanded[i]}  legs: {performed[k]}"
    ImageDraw.Draw(image).text((6, 4), caption, fill=(255, 255, 255))
    images.append(image.quantize(colors=32))
  out = pathlib.Path(args.out)
  tmp = out.with_name(f".{out.name}.tmp.gif")
  images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(round(1000 * every * dt)), loop=0)
  tmp.replace(out)
  print(
    f"wrote {out}: {len(images)} frames, {out.stat().st_size / 1e3:.0f} kB" + (" (the episode fell)" if fell else "")
  )


if __name__ == "__main__":
  main()
