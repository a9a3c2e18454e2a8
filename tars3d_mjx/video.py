"""Videos of a policy with MuJoCo's own renderer: `tars3d eval RUN --video out.mp4|gif`.

The episode runs in MJX (the same env and deterministic policy as the metrics); only the joint
positions come back, and plain MuJoCo draws them. Rendering needs an OpenGL context, chosen by
MUJOCO_GL before MuJoCo is imported: EGL on a GPU machine (`MUJOCO_GL=egl`), OSMesa on a
headless CPU with libOSMesa (`MUJOCO_GL=osmesa`). Without one, `RenderUnavailable` says so (and
`import tars3d_mjx` names a MUJOCO_GL whose library is missing).
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

VIDEO_FORMATS = (".mp4", ".gif")


class RenderUnavailable(RuntimeError):
  """No OpenGL context could be made for MuJoCo's renderer."""


def check_video_path(path) -> pathlib.Path:
  """The path, or a ValueError naming the valid formats."""
  p = pathlib.Path(path)
  if p.suffix.lower() not in VIDEO_FORMATS:
    raise ValueError(f"video file {str(path)!r} has format {p.suffix or '(none)'!r}; valid: {', '.join(VIDEO_FORMATS)}")
  return p


def make_renderer(mj_model, width: int, height: int):
  """A `mujoco.Renderer`, or RenderUnavailable with what to do about it."""
  import mujoco

  try:
    return mujoco.Renderer(mj_model, height=height, width=width)
  except Exception as e:  # the GL loaders fail in several ways: EGLError, FatalError, AttributeError
    backend = os.environ.get("MUJOCO_GL", "(default)")
    raise RenderUnavailable(
      f"cannot render a video: no OpenGL context with MUJOCO_GL={backend} "
      f"({type(e).__name__}: {str(e)[:200] or 'no message'}). Use MUJOCO_GL=egl on a machine with an "
      "NVIDIA driver, or MUJOCO_GL=osmesa with libOSMesa installed; or evaluate without --video "
      "(the metrics do not need it)."
    ) from e


def record_qpos(env, policy, seconds: float, seed: int = 0) -> np.ndarray:
  """[steps + 1, nq] joint positions of one deterministic MJX episode (it stops at a fall)."""
  import jax

  from tars3d_mjx.rollout import jit_with_policy, rollout

  steps = int(round(seconds / env.dt))

  def run(pi, rng):
    s = env.reset(rng)
    _, (qpos, done) = rollout(
      env, lambda obs: pi(obs[None])[0], s, steps, lambda st: (st.pipeline_state.qpos, st.done), batched=False
    )
    return s.pipeline_state.qpos, qpos, jax.numpy.cumprod(1.0 - done)

  q0, qpos, alive = map(np.asarray, jit_with_policy(run, policy)(jax.random.PRNGKey(seed)))
  n = int(alive.sum())  # frames up to and including the first fall
  return np.concatenate([q0[None], qpos[: min(n + 1, steps)]])


def render_frames(
  mj_model, qpos: np.ndarray, width: int = 640, height: int = 480, every: int = 2, distance_m: float = 0.9
) -> list[np.ndarray]:
  """RGB frames of `qpos[::every]`, the camera following the robot from its side."""
  import mujoco

  renderer = make_renderer(mj_model, width, height)
  data = mujoco.MjData(mj_model)
  camera = mujoco.MjvCamera()
  camera.type = mujoco.mjtCamera.mjCAMERA_FREE
  camera.distance, camera.azimuth, camera.elevation = distance_m, 90.0, -15.0
  frames = []
  try:
    for q in qpos[::every]:
      data.qpos[:] = q
      mujoco.mj_forward(mj_model, data)
      camera.lookat[:] = (data.qpos[0], data.qpos[1], 0.12)
      renderer.update_scene(data, camera)
      frames.append(renderer.render().copy())
  finally:
    renderer.close()
  return frames


def write_video(frames: list[np.ndarray], path, fps: float) -> pathlib.Path:
  """Write frames as .gif (Pillow) or .mp4 (imageio with its ffmpeg plugin), atomically."""
  path = check_video_path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
  if path.suffix.lower() == ".gif":
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
  else:
    try:
      import imageio.v2 as imageio

      writer = imageio.get_writer(tmp, fps=fps, codec="libx264", quality=8, macro_block_size=1)
    except Exception as e:  # imageio or its ffmpeg backend missing
      raise RenderUnavailable(
        f"cannot write {path.name}: mp4 needs imageio with imageio-ffmpeg "
        f"({type(e).__name__}: {e}); write a .gif instead"
      ) from e
    with writer:
      for f in frames:
        writer.append_data(f)
  os.replace(tmp, path)
  return path


def record_video(
  env, policy, path, seconds: float = 10.0, seed: int = 0, width: int = 480, height: int = 360, every: int = 4
) -> dict:
  """Roll out one episode and write it to `path`; returns what was written."""
  path = check_video_path(path)
  make_renderer(env.mj_model, 16, 16).close()  # fail before the rollout if there is no GL
  qpos = record_qpos(env, policy, seconds, seed)
  frames = render_frames(env.mj_model, qpos, width, height, every)
  fps = 1.0 / (env.dt * every)
  write_video(frames, path, fps)
  return {"video": str(path), "frames": len(frames), "fps": fps, "seconds": (len(qpos) - 1) * env.dt}
