"""A trained policy as plain numpy: loaded from an exported `.npz` without pickle, run without jax.

File schema (SCHEMA_VERSION 1), every entry a numpy array:
  schema_version, obs_size, action_size, control_dt_s, layer_count, activation ("elu")
  obs_mean [obs], obs_std [obs]                    Brax running-statistics normaliser
  obs = (obs_history_steps + 1) frames of the layout below, newest first (spec field; 0 if absent)
  layer_{i}_kernel [in, out], layer_{i}_bias [out]  policy MLP; the last layer outputs loc and scale
  obs_layout_names, obs_layout_sizes               tars3d_mjx.observation.OBS_LAYOUT, followed by
                                                   modes.COMMAND_LAYOUT for a commanded policy
  source_checksum                                   sha256 of the checkpoint files exported
  the fields of `tars3d_mjx.spec.TaskSpec`          action mapping, rate limits, task facts
"""

from __future__ import annotations

from dataclasses import dataclass
import pathlib
import zipfile

import numpy as np

from tars3d_mjx.spec import REQUIRED_FIELDS as SPEC_FIELDS
from tars3d_mjx.spec import TaskSpec, check_against_robot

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


def network_output(xp, obs, obs_mean, obs_std, layers):
  """The exported network's raw output [..., 2 x actions] (loc, then Brax's pre-softplus scale)
  from observations [..., obs]: normalise, then the ELU MLP `layers` [(kernel, bias), ...]."""
  x = (obs - obs_mean) / obs_std
  for i, (k, b) in enumerate(layers):
    x = x @ k + b
    if i < len(layers) - 1:
      x = xp.where(x > 0, x, xp.expm1(xp.minimum(x, 0)))  # ELU
  return x


def forward(xp, obs, obs_mean, obs_std, layers, action_size: int):
  """The exported network's deterministic action in [-1, 1] from observations [..., obs], in
  numpy (`xp=np`, the robot) or jax.numpy (`xp=jnp`, MJX rollouts of an exported policy): tanh
  of the loc half of `network_output`, Brax's tanh-normal mode."""
  return xp.tanh(network_output(xp, obs, obs_mean, obs_std, layers)[..., :action_size])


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
    if not path.is_file():
      raise PolicyFileError(f"{path}: no such policy file")
    try:
      data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
      raise PolicyFileError(f"{path}: not a readable .npz policy file ({e})") from e
    try:
      with data:
        return cls._from_npz(path, data)
    except PolicyFileError:
      raise
    # A truncated or damaged member, or an object array (which would need pickle).
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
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
    from tars3d_mjx.modes import COMMAND_LAYOUT
    from tars3d_mjx.observation import OBS_LAYOUT

    layout = tuple(zip(data["obs_layout_names"].tolist(), data["obs_layout_sizes"].tolist()))
    commanded = "command_speeds_m_s" in data.files and data["command_speeds_m_s"].size > 0
    expected = OBS_LAYOUT + COMMAND_LAYOUT if commanded else OBS_LAYOUT
    if layout != expected:
      raise PolicyFileError(f"{path}: observation layout {layout} differs from this runtime's {expected}")
    n = int(data["layer_count"])
    layers = sorted(k for k in data.files if k.startswith("layer_") and k.endswith("_kernel"))
    if n < 1 or len(layers) != n:
      raise PolicyFileError(f"{path}: layer_count = {n}, but the file holds {len(layers)} layers")
    try:
      kernels = [data[f"layer_{i}_kernel"].astype(np.float32) for i in range(n)]
      biases = [data[f"layer_{i}_bias"].astype(np.float32) for i in range(n)]
    except KeyError as e:
      raise PolicyFileError(f"{path}: missing entry {e} of a {n}-layer network") from e
    obs_size, action_size = int(data["obs_size"]), int(data["action_size"])
    history = int(data["obs_history_steps"]) if "obs_history_steps" in data.files else 0
    expected_obs = sum(size for _, size in expected) * (history + 1)
    if obs_size != expected_obs:
      raise PolicyFileError(
        f"{path}: obs_size = {obs_size}; the runtime builds {expected_obs} observations "
        f"({history + 1} frame(s) of {sum(size for _, size in expected)})"
      )
    width = obs_size
    for i, (k, b) in enumerate(zip(kernels, biases)):
      if k.ndim != 2 or k.shape[0] != width or b.shape != (k.shape[1],):
        raise PolicyFileError(f"{path}: layer_{i} has kernel {k.shape} and bias {b.shape}; it takes {width} inputs")
      if not (np.all(np.isfinite(k)) and np.all(np.isfinite(b))):
        raise PolicyFileError(f"{path}: layer_{i} holds non-finite weights")
      width = k.shape[1]
    if width != 2 * action_size:
      raise PolicyFileError(
        f"{path}: the last layer outputs {width} values; a policy of {action_size} actions outputs {2 * action_size}"
      )
    obs_mean, obs_std = data["obs_mean"].astype(np.float32), data["obs_std"].astype(np.float32)
    if obs_mean.shape != (obs_size,) or obs_std.shape != (obs_size,) or not np.all(obs_std > 0):
      raise PolicyFileError(f"{path}: obs_mean / obs_std must be [{obs_size}] with a positive std")
    try:
      spec = TaskSpec.from_arrays(data)
      if action_size != len(spec.joint_names):
        raise ValueError(f"action_size = {action_size}, but the spec names {len(spec.joint_names)} joints")
      check_against_robot(spec)
    except (ValueError, KeyError) as e:
      raise PolicyFileError(f"{path}: {e}") from e
    return cls(
      obs_mean,
      obs_std,
      kernels,
      biases,
      action_size,
      spec,
      str(data["source_checksum"]),
    )

  def action(self, obs) -> np.ndarray:
    """Deterministic action in [-1, 1], [..., action_size], from observations [..., obs]."""
    layers = list(zip(self.kernels, self.biases))
    return forward(np, np.asarray(obs, np.float32), self.obs_mean, self.obs_std, layers, self.action_size)
