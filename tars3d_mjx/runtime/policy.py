"""A trained policy as plain numpy: loaded from an exported `.npz` without pickle, run without jax.

File schema (SCHEMA_VERSION 1), every entry a numpy array:
  schema_version, obs_size, action_size, control_dt_s, layer_count, activation ("elu")
  obs_mean [obs], obs_std [obs]                    Brax running-statistics normaliser
  layer_{i}_kernel [in, out], layer_{i}_bias [out]  policy MLP; the last layer outputs loc and scale
  obs_layout_names, obs_layout_sizes               must match tars3d_mjx.observation.OBS_LAYOUT
  source_checksum                                   sha256 of the checkpoint files exported
  the fields of `tars3d_mjx.spec.TaskSpec`          action mapping, rate limits, task facts
"""

from __future__ import annotations

from dataclasses import dataclass
import pathlib

import numpy as np

from tars3d_mjx.spec import FIELDS as SPEC_FIELDS
from tars3d_mjx.spec import TaskSpec

SCHEMA_VERSION = 1
REQUIRED = (
  "schema_version",
  "obs_size",
  "action_size",
  "layer_count",
  "activation",
  "obs_mean",
  "obs_std",
  "obs_layout_names",
  "obs_layout_sizes",
  "source_checksum",
) + SPEC_FIELDS


class PolicyFileError(ValueError):
  """A policy file that is not a valid TARS3D export of this schema."""


def _elu(x):
  return np.where(x > 0, x, np.expm1(np.minimum(x, 0)))


@dataclass
class Policy:
  obs_mean: np.ndarray
  obs_std: np.ndarray
  kernels: list
  biases: list
  action_size: int
  spec: TaskSpec
  source_checksum: str

  @classmethod
  def load(cls, path) -> "Policy":
    path = pathlib.Path(path)
    try:
      data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
      raise PolicyFileError(f"{path}: not a readable .npz policy file ({e})") from e
    try:
      with data:
        return cls._from_npz(path, data)
    except PolicyFileError:
      raise
    except ValueError as e:  # e.g. an object array, which would need pickle
      raise PolicyFileError(f"{path}: unreadable entry ({e})") from e

  @classmethod
  def _from_npz(cls, path, data) -> "Policy":
    missing = [k for k in REQUIRED if k not in data.files]
    if missing:
      raise PolicyFileError(f"{path}: missing entries {missing}; is it a tars3d export?")
    version = int(data["schema_version"])
    if version != SCHEMA_VERSION:
      raise PolicyFileError(f"{path}: schema version {version}, this runtime reads {SCHEMA_VERSION}; re-export it")
    if str(data["activation"]) != "elu":
      raise PolicyFileError(f"{path}: activation {data['activation']!s} unsupported (valid: elu)")
    from tars3d_mjx.observation import OBS_LAYOUT

    layout = tuple(zip(data["obs_layout_names"].tolist(), data["obs_layout_sizes"].tolist()))
    if layout != OBS_LAYOUT:
      raise PolicyFileError(f"{path}: observation layout {layout} differs from this runtime's {OBS_LAYOUT}")
    n = int(data["layer_count"])
    kernels = [data[f"layer_{i}_kernel"].astype(np.float32) for i in range(n)]
    biases = [data[f"layer_{i}_bias"].astype(np.float32) for i in range(n)]
    try:
      spec = TaskSpec.from_arrays(data)
    except ValueError as e:
      raise PolicyFileError(f"{path}: {e}") from e
    return cls(
      data["obs_mean"].astype(np.float32),
      data["obs_std"].astype(np.float32),
      kernels,
      biases,
      int(data["action_size"]),
      spec,
      str(data["source_checksum"]),
    )

  def action(self, obs) -> np.ndarray:
    """Deterministic action in [-1, 1], [..., action_size], from observations [..., obs]."""
    x = (np.asarray(obs, np.float32) - self.obs_mean) / self.obs_std
    for i, (k, b) in enumerate(zip(self.kernels, self.biases)):
      x = x @ k + b
      if i < len(self.kernels) - 1:
        x = _elu(x)
    return np.tanh(x[..., : self.action_size])  # Brax's tanh-normal mode: tanh(loc)
