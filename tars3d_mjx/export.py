"""`tars3d export`: a run's latest checkpoint as one numpy `.npz` the robot runtime loads."""

from __future__ import annotations

import hashlib
import io
import pathlib

import numpy as np

from tars3d_mjx import constants as c
from tars3d_mjx import training
from tars3d_mjx.io import atomic_write_bytes
from tars3d_mjx.observation import OBS_LAYOUT
from tars3d_mjx.runtime.policy import SCHEMA_VERSION


def checkpoint_checksum(run_dir, step: int) -> str:
  root = pathlib.Path(run_dir) / training.CHECKPOINT_DIR / f"{step:012d}"
  h = hashlib.sha256()
  for f in sorted(p for p in root.rglob("*") if p.is_file()):
    h.update(str(f.relative_to(root)).encode())
    h.update(f.read_bytes())
  return h.hexdigest()


def export_arrays(env, params, checksum: str) -> dict:
  """The policy file's entries from an env and Brax (normaliser, policy, value) params."""
  normalizer, policy, _ = params
  layers = policy["params"]
  names = sorted(layers, key=lambda k: int(k.split("_")[-1]))
  out = {
      "schema_version": np.array(SCHEMA_VERSION), "obs_size": np.array(env.observation_size),
      "action_size": np.array(env.action_size), "control_dt_s": np.array(env.dt),
      "layer_count": np.array(len(names)), "activation": np.array("elu"),
      "obs_mean": np.asarray(normalizer.mean, np.float32), "obs_std": np.asarray(normalizer.std, np.float32),
      "obs_layout_names": np.array([n for n, _ in OBS_LAYOUT]), "obs_layout_sizes": np.array([s for _, s in OBS_LAYOUT]),
      "joint_names": np.array(c.ACTUATED_JOINTS), "ctrl_low": np.asarray(env._ctrl_lo),
      "ctrl_high": np.asarray(env._ctrl_hi), "max_step": np.asarray(env._max_step),
      "locked_mask": np.asarray(env._locked), "locked_value": np.asarray(env._locked_value),
      "source_checksum": np.array(checksum),
      "up_kind": np.array(env.UP_KIND),
      "target_dir": np.asarray(env._target_dir), "target_distance_m": np.array(env.config.task.target_distance_m),
      "angular_velocity_scale": np.array(env.config.obs.angular_velocity_scale),
      "dof_vel_scale": np.array(env.config.reward.dof_vel_scale),
  }
  for i, name in enumerate(names):
    out[f"layer_{i}_kernel"] = np.asarray(layers[name]["kernel"], np.float32)
    out[f"layer_{i}_bias"] = np.asarray(layers[name]["bias"], np.float32)
  return out


def export(run_dir, out_path, step: int | None = None) -> pathlib.Path:
  step, tree = training.load_checkpoint_tree(run_dir, step)
  env = training.env_from_run(training.read_run_config(run_dir))
  arrays = export_arrays(env, training.inference_params(tree), checkpoint_checksum(run_dir, step))
  buf = io.BytesIO()
  np.savez(buf, **arrays)
  atomic_write_bytes(out_path, buf.getvalue())
  return pathlib.Path(out_path)
