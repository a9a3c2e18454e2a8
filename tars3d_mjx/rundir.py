"""Run directories: the saved config that rebuilds a run's env and policy, and atomic Orbax
checkpoints of the FULL training state (normaliser, policy, value, optimizer state with the
adapted learning rate, step count).

Run directory:
  config.json           task, env config, PPO config: enough to rebuild env and policy
  checkpoints/<step>/   Orbax PyTree of the training state, plus COMPLETE (written last)
  metrics.jsonl         one JSON line per evaluation and per training log
  tb/                   TensorBoard scalars
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import shutil
import time
import warnings

import jax
import ml_collections
import numpy as np

from tars3d_mjx.config import apply_overrides
from tars3d_mjx.io import atomic_write_text

CHECKPOINT_DIR = "checkpoints"
COMPLETE_MARKER = "COMPLETE"
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
LOCK_FILE = ".lock"
TIMING_FILE = "timing.json"  # one entry per training session of the run (a resume adds one)


def checkpoint_steps(run_dir) -> list[int]:
  """Steps of the complete checkpoints in `run_dir`, ascending. Half-written ones (no
  COMPLETE marker, or Orbax's temporary folders) are skipped."""
  root = pathlib.Path(run_dir) / CHECKPOINT_DIR
  if not root.is_dir():
    return []
  return sorted(int(p.name) for p in root.iterdir() if p.name.isdigit() and (p / COMPLETE_MARKER).is_file())


def checkpointer():
  """An Orbax PyTree checkpointer for this process alone. By default Orbax makes every process
  of a multi-host job meet at barriers inside save/restore; in Brax's loop only process 0
  saves, so those barriers would wait forever on the others (they are training)."""
  import orbax.checkpoint as ocp

  me = ocp.options.MultiprocessingOptions(primary_host=jax.process_index(), active_processes={jax.process_index()})
  return ocp.Checkpointer(ocp.PyTreeCheckpointHandler(multiprocessing_options=me), multiprocessing_options=me)


# Fault injection for the crash tests: "checkpoint:<step>" stops the trainer between Orbax's write
# of that step's checkpoint and its COMPLETE marker, "metrics:<step>" half-way through writing the
# first metrics row of that step, each until the process is killed.
FAULT_PAUSE_ENV = "TARS3D_FAULT_PAUSE"


def fault_pause_at(point: str, step: int) -> bool:
  """Whether TARS3D_FAULT_PAUSE names this point ("checkpoint" or "metrics") and step."""
  return os.environ.get(FAULT_PAUSE_ENV) == f"{point}:{step}"


def fault_pause() -> None:
  """Stop here until killed (the crash tests' kill -9 lands at a known point)."""
  while True:
    time.sleep(1.0)


def save_checkpoint(run_dir, step: int, training_state) -> pathlib.Path:
  """Write the unreplicated training state atomically: Orbax writes to a temporary folder
  and renames it; COMPLETE is written (atomically) only after that."""
  import flax.serialization

  root = pathlib.Path(run_dir).resolve() / CHECKPOINT_DIR
  root.mkdir(parents=True, exist_ok=True)
  path = root / f"{step:012d}"
  if path.exists():  # a half-written leftover of a killed run
    shutil.rmtree(path)
  tree = jax.tree_util.tree_map(np.asarray, flax.serialization.to_state_dict(training_state))
  checkpointer().save(path, tree)
  if fault_pause_at("checkpoint", step):
    fault_pause()
  lr = learning_rate_of(training_state)
  marker = {"step": step, "learning_rate": lr, "time": time.time(), "sha256": checkpoint_checksum(run_dir, step)}
  atomic_write_text(path / COMPLETE_MARKER, json.dumps(marker))
  return path


class CorruptCheckpoint(ValueError):
  """A checkpoint whose files no longer hash to the content hash written when it was saved."""


def verify_checkpoint(run_dir, step: int) -> None:
  """Raise CorruptCheckpoint where the checkpoint's files differ from what was saved.
  Checkpoints written before the hash was recorded pass unchecked."""
  marker = json.loads((pathlib.Path(run_dir) / CHECKPOINT_DIR / f"{step:012d}" / COMPLETE_MARKER).read_text())
  expected = marker.get("sha256")
  if expected is not None and checkpoint_checksum(run_dir, step) != expected:
    raise CorruptCheckpoint(
      f"checkpoint {step} in {run_dir} is corrupt: its files no longer match the content hash written at save"
    )


def load_checkpoint_tree(run_dir, step: int | None = None) -> tuple[int, dict]:
  """(step, state dict) of a complete checkpoint, verified against its content hash.

  By default the latest one; a corrupt or unreadable latest one is skipped with a warning for
  the one before it. A `step` asked for by number must itself be sound."""
  steps = checkpoint_steps(run_dir)
  if not steps:
    raise FileNotFoundError(f"no complete checkpoint in {pathlib.Path(run_dir) / CHECKPOINT_DIR}")
  if step is not None and step not in steps:
    raise FileNotFoundError(f"no complete checkpoint at step {step}; complete steps: {steps}")
  candidates = [step] if step is not None else steps[::-1]
  for i, candidate in enumerate(candidates):
    path = pathlib.Path(run_dir).resolve() / CHECKPOINT_DIR / f"{candidate:012d}"
    try:
      verify_checkpoint(run_dir, candidate)
      tree = checkpointer().restore(path)
    except Exception as e:
      if step is not None:
        raise CorruptCheckpoint(f"checkpoint {candidate} in {run_dir} cannot be used: {e}") from e
      if i + 1 == len(candidates):
        raise CorruptCheckpoint(f"no sound checkpoint in {run_dir}: the earliest, {candidate}, fails too ({e})") from e
      warnings.warn(f"{e}; using the checkpoint at step {candidates[i + 1]} instead", stacklevel=2)
      continue
    return candidate, tree
  raise AssertionError("unreachable")


def truncate_metrics(run_dir, last_step: int) -> int:
  """Drop the metrics rows logged after `last_step` (the checkpoint a run resumes from): the
  resumed run logs them again. Returns how many rows were dropped."""
  path = pathlib.Path(run_dir) / METRICS_FILE
  if not path.is_file():
    return 0
  lines = [line for line in path.read_text().splitlines() if line.strip()]
  keep = []
  for line in lines:
    try:
      row = json.loads(line)
    except json.JSONDecodeError:  # a row cut short by a kill
      continue
    if row.get("step", 0) <= last_step:
      keep.append(line)
  atomic_write_text(path, "".join(f"{line}\n" for line in keep))
  return len(lines) - len(keep)


class RunLocked(FileExistsError):
  """Another trainer holds the run directory."""


class RunLock:
  """An exclusive lock on a run directory while a trainer writes it (`fcntl.flock` on
  `<run>/.lock`, released when the process ends however it ends)."""

  def __init__(self, run_dir):
    self.path = pathlib.Path(run_dir) / LOCK_FILE
    self._file = None

  def __enter__(self):
    import fcntl

    self.path.parent.mkdir(parents=True, exist_ok=True)
    self._file = open(self.path, "a+")
    try:
      fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
      self._file.seek(0)
      holder = self._file.read().strip() or "another process"
      self._file.close()
      raise RunLocked(
        f"{self.path.parent} is being written by another trainer ({holder}); wait for it to finish "
        f"or choose another --out"
      ) from None
    self._file.seek(0)
    self._file.truncate()
    self._file.write(f"pid {os.getpid()}")
    self._file.flush()
    return self

  def __exit__(self, *exc):
    import fcntl

    fcntl.flock(self._file, fcntl.LOCK_UN)
    self._file.close()


def learning_rate_of(training_state) -> float | None:
  """The (adapted) learning rate held in a training state's optimizer state, if any."""
  found = []

  def visit(x):
    hp = getattr(x, "hyperparams", None)
    if isinstance(hp, dict) and "learning_rate" in hp:
      found.append(float(np.asarray(hp["learning_rate"]).reshape(-1)[0]))
    return x

  jax.tree_util.tree_map(visit, training_state.optimizer_state, is_leaf=lambda x: hasattr(x, "hyperparams"))
  return found[0] if found else None


def inference_params(tree: dict):
  """(normaliser, policy, value) params, as Brax's `make_inference_fn` takes them, from a
  checkpoint's state dict."""
  from tars3d_mjx import compat

  compat.import_mjx()
  from brax.training.acme import running_statistics
  import flax.serialization

  n = tree["normalizer_params"]
  template = running_statistics.RunningStatisticsState(
    count=np.zeros(()), mean=np.zeros(1), summed_variance=np.zeros(1), std=np.zeros(1)
  )
  normalizer = flax.serialization.from_state_dict(template, n)
  normalizer = jax.tree_util.tree_map(np.asarray, normalizer)
  return normalizer, tree["params"]["policy"], tree["params"]["value"]


def policy_normalizer(normalizer):
  """The policy's observation statistics: those of "state" where the observations were
  {"state", "privileged_state"} (an asymmetric actor-critic), else the statistics themselves."""
  if not isinstance(normalizer.mean, dict):
    return normalizer
  return normalizer.replace(
    mean=normalizer.mean["state"], summed_variance=normalizer.summed_variance["state"], std=normalizer.std["state"]
  )


def checkpoint_checksum(run_dir, step: int) -> str:
  """sha256 over a checkpoint's files (names and bytes) but its COMPLETE marker: the content
  hash written at save, and what an exported policy came from."""
  root = pathlib.Path(run_dir) / CHECKPOINT_DIR / f"{step:012d}"
  h = hashlib.sha256()
  for f in sorted(p for p in root.rglob("*") if p.is_file() and p.name != COMPLETE_MARKER):
    h.update(str(f.relative_to(root)).encode())
    h.update(f.read_bytes())
  return h.hexdigest()


def env_steps(training_state) -> int:
  """A training state's env step count (Brax may keep it as two uint32 halves)."""
  steps = training_state.env_steps
  if hasattr(steps, "hi"):
    return (int(np.asarray(steps.hi)) << 32) + int(np.asarray(steps.lo))
  return int(np.asarray(steps))


# ---------------------------------------------------------------------------- config.json
def timing_sessions(run_dir) -> list[dict]:
  """The timing breakdowns of timing.json, one per training session (none: [])."""
  path = pathlib.Path(run_dir) / TIMING_FILE
  return json.loads(path.read_text()) if path.is_file() else []


def write_timing(run_dir, summary: dict, session: int | None = None) -> None:
  """A training session's timing breakdown (timing.PhaseTimer.summary) into timing.json: entry
  `session` (0-based) replaced, or appended where there is none (None: appended)."""
  sessions = timing_sessions(run_dir)
  if session is None or session >= len(sessions):
    sessions.append(summary)
  else:
    sessions[session] = summary
  atomic_write_text(pathlib.Path(run_dir) / TIMING_FILE, json.dumps(sessions, indent=2))


def write_run_config(
  run_dir, task: str, env_cfg, ppo_cfg, resume_overrides=None, init_from=None, size: str | None = None
) -> None:
  """config.json; `resume_overrides` lists the PPO and reward settings changed on each resume, with its step."""
  payload = {"task": task, "env_config": env_cfg.to_dict(), "ppo_config": ppo_cfg.to_dict()}
  if size:
    payload["size"] = size
  if resume_overrides:
    payload["resume_overrides"] = resume_overrides
  if init_from:
    payload["init_from"] = init_from
  atomic_write_text(pathlib.Path(run_dir) / CONFIG_FILE, json.dumps(payload, indent=2, default=list))


def read_run_config(run_dir) -> dict:
  path = pathlib.Path(run_dir) / CONFIG_FILE
  if not path.is_file():
    raise FileNotFoundError(f"{path} not found: is {run_dir} a tars3d run directory?")
  return json.loads(path.read_text())


def tuples(value):
  """JSON lists back to the tuples the configs hold."""
  if isinstance(value, list):
    return tuple(tuples(v) for v in value)
  if isinstance(value, dict):
    return {k: tuples(v) for k, v in value.items()}
  return value


# Env config keys added after runs were saved, with the value that reproduces how those runs were
# trained (the behaviour before the key existed). A saved config without them gets these.
ADDED_ENV_KEYS = {
  "termination.min_up_proj": 0.0,  # walk's "went over its feet" fall; runs before it had none
  "reward.target_speed_m_s": 0.0,  # uncapped progress, as before the key existed
  "obs.history_steps": 0,  # the current observation alone, as before the key existed
  "reward.progress_dt": "control",  # progress paid the speed itself before IsaacLab's form
  "physics.solver_iterations": 2,  # the solver settings before they were config keys
  "physics.max_contact_points": 8,
  # Runs trained on a heightfield before the spheres came touched it with the plates; a run
  # trained on the plane never met one, so on rough ground (eval --terrain-amplitude) it gets
  # the truer contact, the spheres (the plates sink 8 mm into a heightfield in MJX).
  "physics.terrain_feet": lambda cfg: "mesh" if cfg.scene == "terrain" else "spheres",
  "physics.terrain_foot_spheres": 5,  # every sphere collided before the key existed
  # Runs trained on a heightfield before the closed form keep MJX's prism collider; on the plane
  # the collider never mattered, so on rough ground (eval --terrain-amplitude) they get today's.
  "physics.heightfield_collider": lambda cfg: "mjx" if cfg.scene == "terrain" else "closed_form",
  # Runs before domain randomization trained the nominal robot.
  "randomize": lambda cfg: _randomize_off(),
  # Runs before the slides had their own encoder noise drew the hips' half-width for them too.
  "randomize.noise_slide_pos_m": lambda cfg: cfg.randomize.noise_joint_pos,
  # Runs before the tilt turned the measured orientation added it to the roll and pitch inputs.
  "randomize.imu_tilt_model": "fields",
  # Runs before the friction draws leaned toward the slippery edge drew it uniformly.
  "randomize.friction_power": 1.0,
  # Runs before the traction cost had none.
  "reward.scales.traction": 0.0,
  "reward.traction_margin": 0.5,
  # Runs before the overspeed cost had none.
  "reward.scales.overspeed": 0.0,
  # Transform runs before the cost of staying in the other mode had none (None: not a transform run).
  "reward.scales.wrong_mode": lambda cfg: 0.0 if "command" in cfg else None,
}


def _randomize_off():
  from tars3d_mjx import randomize

  return randomize.default_config(enabled=False)


def env_from_run(run: dict, overrides: dict | None = None):
  """The env a run was trained in, from its saved config alone (with `overrides` on top)."""
  import tars3d_mjx

  env_cfg = ml_collections.ConfigDict(tuples(run["env_config"]))
  for dotted, value in ADDED_ENV_KEYS.items():
    *parents, leaf = dotted.split(".")
    node = env_cfg
    for key in parents:
      node = node[key]
    if leaf not in node:
      # (dict-valued defaults add a whole group, e.g. `randomize`; None: the key is not the task's)
      value = value(env_cfg) if callable(value) else value
      if value is not None:
        node[leaf] = value
  env_cfg = apply_overrides(env_cfg, overrides, what=f"{run['task']} env config")
  return tars3d_mjx.make_env(run["task"], config=env_cfg)
