"""PPO training of the TARS3D envs with Brax's `ppo.train`: configs, run directories,
atomic Orbax checkpoints of the FULL training state, and resume after a crash or kill.

Brax's own `restore_checkpoint_path` restores only parameters (brax issue #655). Here every
evaluation saves Brax's whole `TrainingState` (normaliser, policy, value, optimizer state with
the adapted learning rate, step count). Brax keeps that state inside `ppo.train`, so
`_StateTap` reads it, and on resume replaces it, where `training_epoch_with_timing` passes it
through the module-level `_strip_weak_type`: once per epoch, before and after the epoch.

Run directory:
  config.json           task, env config, PPO config: enough to rebuild env and policy
  checkpoints/<step>/   Orbax PyTree of the training state, plus COMPLETE (written last)
  metrics.jsonl         one JSON line per evaluation
  tb/                   TensorBoard scalars
"""

from __future__ import annotations

import functools
import json
import math
import pathlib
import shutil
import time
from typing import Any

import jax
import ml_collections
import numpy as np

from tars3d_mjx import compat
from tars3d_mjx.config import apply_overrides
from tars3d_mjx.io import atomic_write_text

CHECKPOINT_DIR = "checkpoints"
COMPLETE_MARKER = "COMPLETE"
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
NETWORK_LAYERS = (400, 200, 100)  # the paper's MLP, ELU, for policy and value


def ppo_config(task: str, full: bool) -> ml_collections.ConfigDict:
  """PPO settings for `task`: the full 2048-env GPU config, or a tiny CPU smoke config."""
  # The full config makes 32 gradient steps (8 minibatches x 4 passes) per 41k samples (one
  # 20-step unroll of 2048 envs). On an H100 (benchmarks/RESULTS.md, 2026-12-14) it rolled at
  # 0.53 m/s after 10M steps and 0.77 m/s after 50M (7.2 min with compilation), where batch 1024 x
  # 32 minibatches (128 gradient steps per 655k samples) was at 0.16 m/s after 15.7M. Brax's
  # evaluation is 1000 sequential steps (~30 s on the card), hence few evaluations.
  cfg = ml_collections.ConfigDict({
      "num_timesteps": 50_000_000, "num_envs": 2048, "num_evals": 6, "num_eval_envs": 64,
      "episode_length": 1000, "unroll_length": 20, "batch_size": 256, "num_minibatches": 8,
      "num_updates_per_batch": 4, "learning_rate": 3e-4, "entropy_cost": 5e-3,
      "discounting": 0.97, "reward_scaling": 1.0, "gae_lambda": 0.95, "clipping_epsilon": 0.2,
      "max_grad_norm": 1.0, "normalize_observations": True,
      "learning_rate_schedule": "ADAPTIVE_KL", "desired_kl": 0.01,
      "policy_layers": NETWORK_LAYERS, "value_layers": NETWORK_LAYERS,
      "max_devices_per_host": 0,  # 0: every local device
      "seed": 0,
  })
  if task == "walk":
    # A longer horizon: with 0.97 walk policies learned to move but fell (0.97 then 0.99 on the
    # CPU; 0.99 from the start walked on an H100 in 7.5 min: benchmarks/RESULTS.md).
    cfg.update({"num_timesteps": 70_000_000, "num_evals": 8, "discounting": 0.99})
  if not full:
    cfg.update({"num_timesteps": 2 * 8 * 10 * 2, "num_envs": 8, "num_evals": 3, "num_eval_envs": 4,
                "episode_length": 50, "unroll_length": 10, "batch_size": 8, "num_minibatches": 2,
                "num_updates_per_batch": 1, "policy_layers": (32, 32), "value_layers": (32, 32)})
  return cfg


# PPO settings a resumed run may change: none changes a shape in the saved state or the epoch
# length (num_timesteps, num_envs, batch sizes, networks would). E.g. a run trained with a short
# horizon that moves but falls, continued with discounting 0.99 so that it learns not to.
RESUME_PPO_KEYS = ("discounting", "entropy_cost", "gae_lambda", "clipping_epsilon", "desired_kl",
                   "max_grad_norm", "reward_scaling")


def check_resume_overrides(overrides) -> None:
  bad = sorted(set(overrides or {}) - set(RESUME_PPO_KEYS))
  if bad:
    raise ValueError(f"PPO settings {', '.join(bad)} cannot change on resume (they change the saved state's "
                     f"shapes or the epoch length); those that can: {', '.join(RESUME_PPO_KEYS)}")


# Env settings a resumed run may change: the reward's (weights, target speed). The observation, the
# action mapping, the physics and the episode stay those the policy and its normaliser learned.
RESUME_ENV_PREFIX = "reward."


def check_resume_env_overrides(overrides) -> None:
  bad = sorted(k for k in (overrides or {}) if not k.startswith(RESUME_ENV_PREFIX))
  if bad:
    raise ValueError(f"env settings {', '.join(bad)} cannot change on resume (the policy learned that env); "
                     f"only the reward's can: {RESUME_ENV_PREFIX}*, e.g. reward.target_speed_m_s=0.25")


def check_batch(cfg, num_devices: int = 1) -> None:
  """Fail before compilation where Brax's PPO would assert: each update is a whole number of
  unrolls of all envs, and the envs split evenly over the devices."""
  samples = cfg.batch_size * cfg.num_minibatches
  if samples % cfg.num_envs:
    raise ValueError(
        f"PPO config: batch_size x num_minibatches = {cfg.batch_size} x {cfg.num_minibatches} = {samples} "
        f"is not a multiple of num_envs = {cfg.num_envs}; e.g. batch_size={max(cfg.num_envs // cfg.num_minibatches, 1)} "
        f"gives one {cfg.unroll_length}-step unroll of every env per update")
  if cfg.num_envs % num_devices:
    raise ValueError(f"PPO config: num_envs = {cfg.num_envs} does not split over {num_devices} devices")


def fit_batch_to_envs(cfg) -> None:
  """With `num_envs` changed and `batch_size` left to its default, keep the default's shape: each
  update one unroll of every env, in `num_minibatches` minibatches (e.g. 8192 envs: 1024 x 8)."""
  if (cfg.batch_size * cfg.num_minibatches) % cfg.num_envs and cfg.num_envs % cfg.num_minibatches == 0:
    cfg.batch_size = cfg.num_envs // cfg.num_minibatches


def steps_per_epoch(cfg) -> int:
  """Env steps Brax runs between two evaluations for PPO config `cfg`."""
  per_step = cfg.batch_size * cfg.unroll_length * cfg.num_minibatches
  epochs = max(cfg.num_evals - 1, 1)
  return int(math.ceil(cfg.num_timesteps / (epochs * per_step))) * per_step


# ---------------------------------------------------------------------------- checkpoints
def checkpoint_steps(run_dir) -> list[int]:
  """Steps of the complete checkpoints in `run_dir`, ascending. Half-written ones (no
  COMPLETE marker, or Orbax's temporary folders) are skipped."""
  root = pathlib.Path(run_dir) / CHECKPOINT_DIR
  if not root.is_dir():
    return []
  return sorted(int(p.name) for p in root.iterdir()
                if p.name.isdigit() and (p / COMPLETE_MARKER).is_file())


def _checkpointer():
  """An Orbax PyTree checkpointer for this process alone. By default Orbax makes every process
  of a multi-host job meet at barriers inside save/restore; in Brax's loop only process 0
  saves, so those barriers would wait forever on the others (they are training)."""
  import orbax.checkpoint as ocp
  me = ocp.options.MultiprocessingOptions(primary_host=jax.process_index(), active_processes={jax.process_index()})
  return ocp.Checkpointer(ocp.PyTreeCheckpointHandler(multiprocessing_options=me), multiprocessing_options=me)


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
  _checkpointer().save(path, tree)
  lr = learning_rate_of(training_state)
  atomic_write_text(path / COMPLETE_MARKER, json.dumps({"step": step, "learning_rate": lr, "time": time.time()}))
  return path


def load_checkpoint_tree(run_dir, step: int | None = None) -> tuple[int, dict]:
  """(step, state dict) of a complete checkpoint (the latest by default)."""
  steps = checkpoint_steps(run_dir)
  if not steps:
    raise FileNotFoundError(f"no complete checkpoint in {pathlib.Path(run_dir) / CHECKPOINT_DIR}")
  step = steps[-1] if step is None else step
  if step not in steps:
    raise FileNotFoundError(f"no complete checkpoint at step {step}; complete steps: {steps}")
  path = pathlib.Path(run_dir).resolve() / CHECKPOINT_DIR / f"{step:012d}"
  return step, _checkpointer().restore(path)


def learning_rate_of(training_state) -> float | None:
  """The (adapted) learning rate held in a training state's optimizer state, if any."""
  found = []

  def visit(x):
    hp = getattr(x, "hyperparams", None)
    if isinstance(hp, dict) and "learning_rate" in hp:
      found.append(float(np.asarray(hp["learning_rate"]).reshape(-1)[0]))
    return x

  jax.tree_util.tree_map(visit, training_state.optimizer_state,
                         is_leaf=lambda x: hasattr(x, "hyperparams"))
  return found[0] if found else None


def inference_params(tree: dict):
  """(normaliser, policy, value) params, as Brax's `make_inference_fn` takes them, from a
  checkpoint's state dict."""
  from brax.training.acme import running_statistics
  import flax.serialization
  n = tree["normalizer_params"]
  template = running_statistics.RunningStatisticsState(
      count=np.zeros(()), mean=np.zeros(1), summed_variance=np.zeros(1), std=np.zeros(1))
  normalizer = flax.serialization.from_state_dict(template, n)
  normalizer = jax.tree_util.tree_map(np.asarray, normalizer)
  return normalizer, tree["params"]["policy"], tree["params"]["value"]


class _StateTap:
  """Reads (and on resume or --init-from, replaces) Brax PPO's TrainingState at each epoch boundary."""

  def __init__(self, resume_tree: dict | None, num_devices: int, init_tree: dict | None = None):
    self.latest = None
    self.resumed = None  # (step, learning rate) of the state injected on resume
    self.initialised = False  # whether a source run's parameters replaced the fresh ones
    self._resume_tree = resume_tree
    self._init_tree = init_tree
    self._num_devices = num_devices

  def __call__(self, original, tree):
    from brax.training.agents.ppo import train as ppo_train
    import flax.serialization
    out = original(tree)
    if not (isinstance(out, tuple) and out and isinstance(out[0], ppo_train.TrainingState)):
      return out
    if len(out) == 2 and (self._resume_tree is not None or self._init_tree is not None):
      template = jax.tree_util.tree_map(lambda x: np.asarray(x[0]), out[0])
      if self._resume_tree is not None:
        saved = self._resume_tree
      else:
        # A new run started from another run's policy: its normaliser, policy and value replace
        # the fresh ones; the optimizer state (fresh learning rate) and step count stay the new run's.
        saved = dict(flax.serialization.to_state_dict(template), params=self._init_tree["params"],
                     normalizer_params=self._init_tree["normalizer_params"])
      restored = flax.serialization.from_state_dict(template, saved)
      restored = jax.tree_util.tree_map(lambda t, r: np.asarray(r, dtype=t.dtype), template, restored)
      if self._resume_tree is not None:
        self.resumed = (int(_env_steps(restored)), learning_rate_of(restored))
      else:
        self.initialised = True
      devices = jax.local_devices()[:self._num_devices]
      out = (compat.device_put_replicated(restored, devices),) + tuple(out[1:])
      self._resume_tree = self._init_tree = None
    if len(out) == 3:
      self.latest = out[0]
    return out

  def unreplicated(self):
    return jax.tree_util.tree_map(lambda x: np.asarray(x[0]), self.latest)


def _env_steps(training_state) -> int:
  steps = training_state.env_steps
  if hasattr(steps, "hi"):
    return (int(np.asarray(steps.hi)) << 32) + int(np.asarray(steps.lo))
  return int(np.asarray(steps))


# ---------------------------------------------------------------------------- the run
def make_network_factory(cfg):
  from brax.training.agents.ppo import networks as ppo_networks
  import flax.linen as nn
  return functools.partial(ppo_networks.make_ppo_networks,
                           policy_hidden_layer_sizes=tuple(cfg.policy_layers),
                           value_hidden_layer_sizes=tuple(cfg.value_layers), activation=nn.elu)


INIT_PPO_KEYS = ("policy_layers", "value_layers", "normalize_observations")  # shapes of what --init-from copies


def init_from_source(source_dir, env, ppo_cfg, ppo_overrides=None) -> tuple[dict, dict]:
  """Check that `source_dir`'s latest checkpoint can start a new run in `env` and return
  (its state dict, a record for config.json). The new run takes the source's network (its
  layers are copied into `ppo_cfg`); the observation and action sizes must match."""
  source = read_run_config(source_dir)
  src_ppo = source["ppo_config"]
  for key in INIT_PPO_KEYS:
    mine, theirs = (ppo_overrides or {}).get(key), src_ppo[key]
    if mine is not None and _tuples(mine) != _tuples(theirs):
      raise ValueError(f"--init-from {source_dir}: {key}={mine} differs from the source run's {_tuples(theirs)}; "
                       f"the new run takes the source's network, so leave {key} unset")
    ppo_cfg[key] = _tuples(theirs)
  step, tree = load_checkpoint_tree(source_dir)
  obs_size = int(np.asarray(tree["normalizer_params"]["mean"]).shape[-1])
  if obs_size != env.observation_size:
    raise ValueError(f"--init-from {source_dir}: its policy observes {obs_size} values, the {env.__class__.__name__.lower()} "
                     f"env {env.observation_size}")
  policy = tree["params"]["policy"]["params"]
  last = sorted(policy, key=lambda name: int(name.rsplit("_", 1)[-1]))[-1]
  act_size = int(np.asarray(policy[last]["bias"]).shape[-1]) // 2  # mean and scale per action
  if act_size != env.action_size:
    raise ValueError(f"--init-from {source_dir}: its policy outputs {act_size} actions, the env takes {env.action_size}")
  return tree, {"run": str(source_dir), "task": source["task"], "step": step}


def write_run_config(run_dir, task: str, env_cfg, ppo_cfg, resume_overrides=None, init_from=None) -> None:
  """config.json; `resume_overrides` lists the PPO and reward settings changed on each resume, with its step."""
  payload = {"task": task, "env_config": env_cfg.to_dict(), "ppo_config": ppo_cfg.to_dict()}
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


def _tuples(value):
  """JSON lists back to the tuples the configs hold."""
  if isinstance(value, list):
    return tuple(_tuples(v) for v in value)
  if isinstance(value, dict):
    return {k: _tuples(v) for k, v in value.items()}
  return value


# Env config keys added after runs were saved, with the value that reproduces how those runs were
# trained (the behaviour before the key existed). A saved config without them gets these.
ADDED_ENV_KEYS = {
    "termination.min_up_proj": 0.0,  # walk's "went over its feet" fall; runs before it had none
    "reward.target_speed_m_s": 0.0,  # uncapped progress, as before the key existed
    "physics.solver_iterations": 2,  # the solver settings before they were config keys
    "physics.max_contact_points": 8,
    # Runs trained on a heightfield before the spheres came touched it with the plates; a run
    # trained on the plane never met one, so on rough ground (eval --terrain-amplitude) it gets
    # the truer contact, the spheres (the plates sink 8 mm into a heightfield in MJX).
    "physics.terrain_feet": lambda cfg: "mesh" if cfg.scene == "terrain" else "spheres",
}


def env_from_run(run: dict, overrides: dict | None = None):
  """The env a run was trained in, from its saved config alone (with `overrides` on top)."""
  import tars3d_mjx
  env_cfg = ml_collections.ConfigDict(_tuples(run["env_config"]))
  for dotted, value in ADDED_ENV_KEYS.items():
    *parents, leaf = dotted.split(".")
    node = env_cfg
    for key in parents:
      node = node[key]
    if leaf not in node:
      node[leaf] = value(env_cfg) if callable(value) else value
  env_cfg = apply_overrides(env_cfg, overrides, what=f"{run['task']} env config")
  return tars3d_mjx.make_env(run["task"], config=env_cfg)


def maybe_init_distributed() -> bool:
  """Join a multi-host run when TARS3D_COORDINATOR (host:port), TARS3D_NUM_PROCESSES and
  TARS3D_PROCESS_ID are set: every host runs the same `tars3d train` command. Must run before
  jax touches a device. Process 0 writes the run directory; the others only compute."""
  import os
  address = os.environ.get("TARS3D_COORDINATOR")
  if not address:
    return False
  if jax.distributed.is_initialized():
    return True
  try:
    n, i = int(os.environ["TARS3D_NUM_PROCESSES"]), int(os.environ["TARS3D_PROCESS_ID"])
  except (KeyError, ValueError) as e:
    raise ValueError("TARS3D_COORDINATOR is set: also set TARS3D_NUM_PROCESSES and TARS3D_PROCESS_ID "
                     f"to integers ({e})") from e
  # CPU processes need a collectives backend for cross-process psum (GPUs use NCCL).
  jax.config.update("jax_cpu_collectives_implementation", "gloo")
  jax.distributed.initialize(coordinator_address=address, num_processes=n, process_id=i)
  return True


def train(task: str, run_dir, env_overrides: dict | None = None, ppo_overrides: dict | None = None,
          full: bool | None = None, resume: bool = False, progress: bool = True, init_from=None) -> dict:
  """Train (or resume) a run; returns a summary with the final step and metrics.

  `init_from`: a run directory whose latest checkpoint's normaliser, policy and value start this
  new run (e.g. the `roll` policy on the `terrain` task); its optimizer and step count start fresh."""
  import tars3d_mjx
  from brax.training.agents.ppo import train as ppo_train
  compat.install()
  if maybe_init_distributed() and jax.default_backend() == "cpu":
    # Gloo opens its cross-process context at the first collective and gives the peers only 30 s
    # to meet there; in Brax's loop process 0 first compiles and runs the evaluator alone, so
    # the other processes would wait longer. Open it now, while all processes are in step.
    from jax.experimental import multihost_utils
    multihost_utils.sync_global_devices("tars3d train: open the collectives")
  is_main = jax.process_index() == 0  # in a multi-host run only process 0 writes files
  run_dir = pathlib.Path(run_dir)
  init_tree = None
  if resume and init_from is not None:
    raise ValueError("--init-from starts a new run; a resumed run already has its parameters (drop one of them)")
  if resume:
    check_resume_overrides(ppo_overrides)
    check_resume_env_overrides(env_overrides)
    run = read_run_config(run_dir)
    task = run["task"]
    ppo_cfg = ml_collections.ConfigDict(_tuples(run["ppo_config"]))
    env = env_from_run(run, env_overrides)
    env_cfg = env.config
    if ppo_overrides:
      ppo_cfg = apply_overrides(ppo_cfg, ppo_overrides, what="PPO config")
    if (ppo_overrides or env_overrides) and is_main:
      change = {"from_step": (checkpoint_steps(run_dir) or [0])[-1]}
      if ppo_overrides:
        change["ppo"] = dict(ppo_overrides)
      if env_overrides:
        change["env"] = dict(env_overrides)
      write_run_config(run_dir, task, env_cfg, ppo_cfg, resume_overrides=run.get("resume_overrides", []) + [change],
                       init_from=run.get("init_from"))
  else:
    if full is None:
      full = jax.default_backend() == "gpu"
    env_cfg = apply_overrides(tars3d_mjx.default_config(task), env_overrides, what=f"{task} env config")
    ppo_cfg = apply_overrides(ppo_config(task, full), ppo_overrides, what="PPO config")
    if "batch_size" not in (ppo_overrides or {}):
      fit_batch_to_envs(ppo_cfg)
    env_cfg.episode_length = ppo_cfg.episode_length
    env = tars3d_mjx.make_env(task, config=env_cfg)
    if checkpoint_steps(run_dir):
      raise FileExistsError(f"{run_dir} already holds checkpoints; resume it with --resume {run_dir} "
                            "or choose another --out")
    init_record = None
    if init_from is not None:
      init_tree, init_record = init_from_source(init_from, env, ppo_cfg, ppo_overrides)
    run_dir.mkdir(parents=True, exist_ok=True)
    if is_main:
      write_run_config(run_dir, task, env_cfg, ppo_cfg, init_from=init_record)

  per_epoch = steps_per_epoch(ppo_cfg)
  total_epochs = max(ppo_cfg.num_evals - 1, 1)
  total_steps = per_epoch * total_epochs
  resume_tree, done_steps = None, 0
  if resume and checkpoint_steps(run_dir):
    done_steps, resume_tree = load_checkpoint_tree(run_dir)
  elif resume and run.get("init_from"):  # killed before its first checkpoint: start from the source again
    init_from = run["init_from"]["run"]
    init_tree, _ = init_from_source(init_from, env, ppo_cfg)
  remaining_epochs = total_epochs - done_steps // per_epoch
  if remaining_epochs <= 0:
    return {"step": done_steps, "total_steps": total_steps, "resumed_from": None, "metrics": {}}

  num_devices = ppo_cfg.max_devices_per_host or jax.local_device_count()
  check_batch(ppo_cfg, num_devices * jax.process_count())
  tap = _StateTap(resume_tree, num_devices, init_tree)  # init_tree only where there is no checkpoint
  logger = _RunLogger(run_dir, total_steps, done_steps, progress) if is_main else _NullLogger()
  resumed_step = done_steps

  def policy_params_fn(step, make_policy, params):
    if tap.latest is None or step <= resumed_step:
      return  # Brax calls this once before training, with the initial parameters
    if is_main:
      save_checkpoint(run_dir, int(step), tap.unreplicated())

  def progress_fn(step, metrics):
    if step <= resumed_step and (resume_tree is not None or init_tree is not None):
      return  # the pre-training evaluation of a resumed (or --init-from) run sees the fresh initial policy
    extra = {"num_devices": num_devices, "num_processes": jax.process_count()}
    if tap.resumed is not None:
      extra.update(resumed_from_step=tap.resumed[0], resumed_learning_rate=tap.resumed[1])
    logger.log(int(step), metrics, extra)

  original = ppo_train._strip_weak_type
  ppo_train._strip_weak_type = functools.partial(tap, original)
  try:
    _, params, metrics = ppo_train.train(
        environment=env,
        num_timesteps=remaining_epochs * per_epoch,
        num_evals=remaining_epochs + 1,
        episode_length=ppo_cfg.episode_length,
        num_envs=ppo_cfg.num_envs,
        num_eval_envs=ppo_cfg.num_eval_envs,
        unroll_length=ppo_cfg.unroll_length,
        batch_size=ppo_cfg.batch_size,
        num_minibatches=ppo_cfg.num_minibatches,
        num_updates_per_batch=ppo_cfg.num_updates_per_batch,
        learning_rate=ppo_cfg.learning_rate,
        entropy_cost=ppo_cfg.entropy_cost,
        discounting=ppo_cfg.discounting,
        reward_scaling=ppo_cfg.reward_scaling,
        gae_lambda=ppo_cfg.gae_lambda,
        clipping_epsilon=ppo_cfg.clipping_epsilon,
        max_grad_norm=ppo_cfg.max_grad_norm,
        normalize_observations=ppo_cfg.normalize_observations,
        learning_rate_schedule=ppo_cfg.learning_rate_schedule,
        desired_kl=ppo_cfg.desired_kl,
        max_devices_per_host=ppo_cfg.max_devices_per_host or None,
        network_factory=make_network_factory(ppo_cfg),
        seed=ppo_cfg.seed + done_steps // per_epoch,  # fresh randomness after a resume
        progress_fn=progress_fn,
        policy_params_fn=policy_params_fn,
        log_training_metrics=True,
    )
  finally:
    ppo_train._strip_weak_type = original
    logger.close()
  return {"step": checkpoint_steps(run_dir)[-1] if checkpoint_steps(run_dir) else 0,
          "total_steps": total_steps, "resumed_from": tap.resumed, "initialised_from": tap.initialised and init_from,
          "metrics": {k: float(np.asarray(v)) for k, v in metrics.items()}}


class _NullLogger:
  """The logger of a multi-host run's non-zero processes: process 0 logs for all."""

  def log(self, *args, **kwargs) -> None:
    pass

  def close(self) -> None:
    pass


class _RunLogger:
  """Progress bar, metrics.jsonl and TensorBoard scalars for one run."""

  def __init__(self, run_dir: pathlib.Path, total: int, initial: int, progress: bool):
    from tqdm.auto import tqdm
    self._jsonl = open(run_dir / METRICS_FILE, "a")
    self._bar = tqdm(total=total, initial=initial, unit="step", unit_scale=True,
                     disable=not progress, dynamic_ncols=True)
    self._last = initial
    self._t0 = time.time()
    try:
      from tensorboardX import SummaryWriter
      self._tb = SummaryWriter(str(run_dir / "tb"))
    except ImportError:  # TensorBoard is optional: metrics.jsonl has everything
      self._tb = None

  def log(self, step: int, metrics: dict[str, Any], extra: dict) -> None:
    scalars = {k: float(np.asarray(v)) for k, v in metrics.items() if np.size(v) == 1}
    record = {"step": step, "wall_s": time.time() - self._t0, **scalars, **extra}
    self._jsonl.write(json.dumps(record) + "\n")
    self._jsonl.flush()
    if self._tb is not None:
      for k, v in scalars.items():
        self._tb.add_scalar(k, v, step)
      self._tb.flush()
    self._bar.update(max(step - self._last, 0))
    self._last = max(step, self._last)
    post = {"reward": scalars.get("eval/episode_reward"), "sps": scalars.get("training/sps")}
    self._bar.set_postfix({k: f"{v:.3g}" for k, v in post.items() if v is not None})

  def close(self) -> None:
    self._bar.close()
    self._jsonl.close()
    if self._tb is not None:
      self._tb.close()
