"""`tars3d export`: a run's latest checkpoint as one numpy `.npz` the robot runtime loads."""

from __future__ import annotations

import io
import pathlib

import numpy as np

from tars3d_mjx import rundir
from tars3d_mjx.io import atomic_write_bytes
from tars3d_mjx.runtime.policy import SCHEMA_VERSION


def export_arrays(env, params, checksum: str) -> dict:
  """The policy file's entries from an env and Brax (normaliser, policy, value) params."""
  normalizer, policy, _ = params
  normalizer = rundir.policy_normalizer(normalizer)  # the value function's inputs stay behind
  layers = policy["params"]
  names = sorted(layers, key=lambda k: int(k.split("_")[-1]))
  out = {
    "schema_version": np.array(SCHEMA_VERSION),
    "obs_size": np.array(env.policy_observation_size),
    "action_size": np.array(env.action_size),
    "layer_count": np.array(len(names)),
    "activation": np.array("elu"),
    "obs_mean": np.asarray(normalizer.mean, np.float32),
    "obs_std": np.asarray(normalizer.std, np.float32),
    "obs_layout_names": np.array([n for n, _ in env.observation_layout]),
    "obs_layout_sizes": np.array([s for _, s in env.observation_layout]),
    "source_checksum": np.array(checksum),
    **env.task_spec.to_arrays(),
  }
  for i, name in enumerate(names):
    out[f"layer_{i}_kernel"] = np.asarray(layers[name]["kernel"], np.float32)
    out[f"layer_{i}_bias"] = np.asarray(layers[name]["bias"], np.float32)
  return out


def export(run_dir, out_path, step: int | None = None) -> pathlib.Path:
  step, tree = rundir.load_checkpoint_tree(run_dir, step)
  env = rundir.env_from_run(rundir.read_run_config(run_dir))
  arrays = export_arrays(env, rundir.inference_params(tree), rundir.checkpoint_checksum(run_dir, step))
  buf = io.BytesIO()
  np.savez(buf, **arrays)
  atomic_write_bytes(out_path, buf.getvalue())
  return pathlib.Path(out_path)
