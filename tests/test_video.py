"""Videos: the format check, and MuJoCo's renderer drawing the robot (or a clear no-GL message)."""

import json
import os
import subprocess
import sys

import pytest

from tars3d_mjx import video

RENDER_SCRIPT = r"""
import json, sys
import numpy as np
from tars3d_mjx import model, video
m = model.load_model("flat")
q = np.tile(m.qpos0, (6, 1)); q[:, 2] = 0.13; q[:, 0] = np.linspace(0, 0.05, 6)
try:
  frames = video.render_frames(m, q, width=96, height=64, every=1)
except video.RenderUnavailable as e:
  print(json.dumps({"unavailable": str(e)})); sys.exit(0)
path = video.write_video(frames, sys.argv[1], fps=50)
print(json.dumps({"frames": len(frames), "shape": list(frames[0].shape),
                  "std": float(np.std(frames[0])), "bytes": path.stat().st_size}))
"""


def test_video_path_must_be_mp4_or_gif(tmp_path):
  with pytest.raises(ValueError, match=r"'\.avi'.*valid: \.mp4, \.gif"):
    video.check_video_path(tmp_path / "clip.avi")
  assert video.check_video_path(tmp_path / "clip.GIF").suffix == ".GIF"


@pytest.mark.parametrize("backend", ["osmesa", "egl"])
def test_renders_a_gif_or_says_why_not(tmp_path, backend):
  out = tmp_path / "clip.gif"
  env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
  proc = subprocess.run(
    [sys.executable, "-c", RENDER_SCRIPT, str(out)], env=env, capture_output=True, text=True, timeout=300
  )
  if proc.returncode != 0:  # MuJoCo itself could not load this GL backend: named at import
    assert f"MuJoCo could not load its OpenGL backend MUJOCO_GL={backend}" in proc.stderr, proc.stderr[-2000:]
    assert "unset MUJOCO_GL" in proc.stderr and not out.exists()
    return
  result = json.loads(proc.stdout.strip().splitlines()[-1])
  if "unavailable" in result:  # no GL of this kind here: the message must say what to do
    assert f"MUJOCO_GL={backend}" in result["unavailable"] and "without --video" in result["unavailable"]
    assert not out.exists()
  else:
    assert result["frames"] == 6 and result["shape"] == [64, 96, 3]
    assert result["std"] > 1.0  # a drawn scene, not a blank frame
    assert out.is_file() and result["bytes"] > 1000
