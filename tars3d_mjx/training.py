"""PPO training of the TARS3D envs with Brax's `ppo.train`, resumable after a crash or kill.

Every evaluation saves Brax's whole `TrainingState` (`rundir.save_checkpoint`); Brax keeps
that state inside `ppo.train`, so `_StateTap` reads it at each epoch boundary (and on resume,
or with `init_from`, replaces it) through `compat.training_state_hook`.
"""

from __future__ import annotations

import contextlib
import json
import pathlib
import shutil
import sys
import time
from typing import Any

import jax
import ml_collections
import numpy as np

from tars3d_mjx import compat, rundir, timing
from tars3d_mjx import ppo_config as ppo_lib
from tars3d_mjx import spec as spec_lib
from tars3d_mjx.config import apply_overrides

# Env settings a resumed run may change: the reward's (weights, target speed). The observation, the
# action mapping, the physics and the episode stay those the policy and its normaliser learned.
RESUME_ENV_PREFIX = "reward."


def check_resume_env_overrides(overrides) -> None:
  bad = sorted(k for k in (overrides or {}) if not k.startswith(RESUME_ENV_PREFIX))
  if bad:
    raise ValueError(
      f"env settings {', '.join(bad)} cannot change on resume (the policy learned that env); "
      f"only the reward's can: {RESUME_ENV_PREFIX}*, e.g. reward.target_speed_m_s=0.25"
    )


class _StateTap:
  """Reads (and on resume or --init-from, replaces) Brax PPO's TrainingState at each epoch boundary."""

  def __init__(self, resume_tree: dict | None, num_devices: int, init_tree: dict | None = None, on_epoch_end=None):
    self.latest = None
    self.resumed = None  # (step, learning rate) of the state injected on resume
    self.initialised = False  # whether a source run's parameters replaced the fresh ones
    self._resume_tree = resume_tree
    self._init_tree = init_tree
    self._num_devices = num_devices
    self._on_epoch_end = on_epoch_end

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
        # A new run started from another run's policy (or a policy file's): its normaliser, policy
        # and value replace the fresh ones; the optimizer (fresh learning rate) and step count stay.
        saved = complete_init_tree(flax.serialization.to_state_dict(template), self._init_tree)
      restored = flax.serialization.from_state_dict(template, saved)
      restored = jax.tree_util.tree_map(lambda t, r: np.asarray(r, dtype=t.dtype), template, restored)
      if self._resume_tree is not None:
        self.resumed = (rundir.env_steps(restored), rundir.learning_rate_of(restored))
      else:
        self.initialised = True
      devices = jax.local_devices()[: self._num_devices]
      out = (compat.device_put_replicated(restored, devices),) + tuple(out[1:])
      self._resume_tree = self._init_tree = None
    if len(out) == 3:
      self.latest = out[0]
      if self._on_epoch_end is not None:
        self._on_epoch_end()
    return out

  def unreplicated(self):
    # The first device's copy, indexed on the host: `x[0]` on the device compiles a program per leaf shape.
    return jax.tree_util.tree_map(lambda x: np.asarray(x.addressable_shards[0].data)[0], self.latest)


# ---------------------------------------------------------------------------- --init-from
INIT_PPO_KEYS = ("policy_layers", "value_layers", "normalize_observations")  # shapes of what --init-from copies


def init_from_source(source_dir, env, ppo_cfg, ppo_overrides=None) -> tuple[dict, dict]:
  """Check that `source_dir`'s latest checkpoint can start a new run in `env` and return
  (its state dict, a record for config.json). The new run takes the source's network (its
  layers are copied into `ppo_cfg`); the observation and action sizes must match. A `.npz`
  source is an exported policy file (`init_from_policy_file`)."""
  if pathlib.Path(source_dir).suffix == ".npz":
    return init_from_policy_file(source_dir, env, ppo_cfg, ppo_overrides)
  source = rundir.read_run_config(source_dir)
  src_ppo = source["ppo_config"]
  for key in INIT_PPO_KEYS:
    mine, theirs = (ppo_overrides or {}).get(key), src_ppo[key]
    if mine is not None and rundir.tuples(mine) != rundir.tuples(theirs):
      raise ValueError(
        f"--init-from {source_dir}: {key}={mine} differs from the source run's {rundir.tuples(theirs)}; "
        f"the new run takes the source's network, so leave {key} unset"
      )
    ppo_cfg[key] = rundir.tuples(theirs)
  step, tree = rundir.load_checkpoint_tree(source_dir)
  mean = tree["normalizer_params"]["mean"]
  obs_size = int(np.asarray(mean["state"] if isinstance(mean, dict) else mean).shape[-1])
  widened = False
  if takes_command_after(env, obs_size):
    # A single-task run (walk) starting a commanded one (transform): the command inputs join
    # with zero weights, so the new run starts as the source policy whatever the command.
    tree, widened = widen_observation(tree, obs_size, env.policy_observation_size - obs_size), True
  elif obs_size != env.policy_observation_size:
    raise ValueError(
      f"--init-from {source_dir}: its policy observes {obs_size} values, the {env.__class__.__name__.lower()} "
      f"env {env.policy_observation_size}"
    )
  policy = tree["params"]["policy"]["params"]
  last = sorted(policy, key=lambda name: int(name.rsplit("_", 1)[-1]))[-1]
  act_size = int(np.asarray(policy[last]["bias"]).shape[-1]) // 2  # mean and scale per action
  if act_size != env.action_size:
    raise ValueError(
      f"--init-from {source_dir}: its policy outputs {act_size} actions, the env takes {env.action_size}"
    )
  record = {"run": str(source_dir), "task": source["task"], "step": step}
  if widened:
    record["command_inputs_added"] = env.policy_observation_size - obs_size
  return tree, record


# The samples an exported policy's normaliser statistics count as when they start a new run (a
# file keeps the statistics, not their count): the order of a trained run's, so that the new
# task's first batches move them as they would move the source run's own.
POLICY_FILE_SAMPLES = 10_000_000


def init_from_policy_file(path, env, ppo_cfg, ppo_overrides=None) -> tuple[dict, dict]:
  """(a partial state dict, a record for config.json) for a new run started from an exported
  policy (`tars3d export`, e.g. `policies/walk.npz`): its policy network and its normaliser's
  mean and std, counted as POLICY_FILE_SAMPLES samples. The file holds no value function: the
  new run's fresh critic stays (`complete_init_tree`). The observation layout, action mapping
  and control period must be the env's; a single-task policy starting a commanded env
  (transform) takes the command inputs with zero weights."""
  from tars3d_mjx import modes
  from tars3d_mjx.observation import OBS_LAYOUT
  from tars3d_mjx.runtime.policy import Policy

  policy = Policy.load(path)  # checks that its layout is the observation's, with the command if it takes one
  where = f"--init-from {path}"
  layout = OBS_LAYOUT + modes.COMMAND_LAYOUT if policy.spec.takes_command else OBS_LAYOUT
  obs_size = policy.obs_mean.shape[0]
  widened = takes_command_after(env, obs_size) and layout == tuple(env.observation_layout)[: len(layout)]
  if not widened and layout != tuple(env.observation_layout):
    raise ValueError(
      f"{where}: its policy observes {layout}, the {env.__class__.__name__.lower()} env {tuple(env.observation_layout)}"
    )
  spec_lib.check_same_action_mapping(policy.spec, env.task_spec, where)
  if policy.spec.obs_history_steps != env.observation_history_steps:
    raise ValueError(
      f"{where}: its policy sees {policy.spec.obs_history_steps} earlier observation(s), the env "
      f"{env.observation_history_steps} (obs.history_steps)"
    )
  hidden = tuple(int(k.shape[1]) for k in policy.kernels[:-1])
  for key, value in (("policy_layers", hidden), ("normalize_observations", True)):
    given = (ppo_overrides or {}).get(key)
    if given is not None and rundir.tuples(given) != value:
      raise ValueError(
        f"{where}: {key}={given} differs from the policy file's {value}; the new run takes the "
        f"file's network, so leave {key} unset"
      )
    ppo_cfg[key] = value
  count = float(POLICY_FILE_SAMPLES)
  std = policy.obs_std.astype(np.float32)
  tree = {
    "params": {
      "policy": {
        "params": {
          f"hidden_{i}": {"kernel": k, "bias": b} for i, (k, b) in enumerate(zip(policy.kernels, policy.biases))
        }
      }
    },
    "normalizer_params": {
      "mean": policy.obs_mean.astype(np.float32),
      "std": std,
      "summed_variance": (std.astype(np.float64) ** 2 * count).astype(np.float32),
      "count": count,
    },
  }
  if widened:
    tree = widen_observation(tree, obs_size, env.policy_observation_size - obs_size)
  record = {"policy": str(path), "source_checksum": policy.source_checksum}
  if widened:
    record["command_inputs_added"] = env.policy_observation_size - obs_size
  return tree, record


def needs_critic_warmup(init_tree: dict | None, ppo_cfg) -> bool:
  """Whether a new run's start `init_tree` lacks a value function (a policy file's) and the
  config asks for a critic warm-up (`critic_warmup_steps`; runs saved without the key: none)."""
  return init_tree is not None and "value" not in init_tree["params"] and ppo_cfg.get("critic_warmup_steps", 0) > 0


def critic_warmup(env, ppo_cfg, init_tree: dict, num_devices: int, seed: int) -> tuple[dict, float | None]:
  """Train a fresh value function on a held policy: `critic_warmup_steps` env steps of Brax's
  PPO from `init_tree` with the policy's gradients stopped (`ppo_config.make_network_factory`)
  and a fixed learning rate (the KL-adaptive one would climb on a policy that does not move).
  Returns (the start for the run: the policy as given, the trained value function and the
  normaliser updated by the warm-up's samples; the held policy's evaluation speed in m/s)."""
  from brax.training.agents.ppo import train as ppo_train
  import flax.serialization

  tap = _StateTap(None, num_devices, init_tree)
  evals = []

  def progress_fn(step, metrics):
    if "eval/episode_reward" in metrics and tap.latest is not None:
      evals.append(mean_eval_speed(metrics))

  kwargs = ppo_lib.ppo_train_kwargs(ppo_cfg, env, hold_policy=True)
  kwargs["learning_rate_schedule"] = "NONE"
  with compat.training_state_hook(tap):
    ppo_train.train(
      environment=env,
      num_timesteps=int(ppo_cfg.critic_warmup_steps),
      num_evals=2,
      **kwargs,
      seed=seed,
      progress_fn=progress_fn,
    )
  state = flax.serialization.to_state_dict(tap.unreplicated())
  warmed = {"params": state["params"], "normalizer_params": state["normalizer_params"]}
  return warmed, (evals[-1] if evals else None)


def complete_init_tree(template: dict, init: dict) -> dict:
  """The state dict that starts a new run from `init` (`init_from_source`), on the new run's
  fresh state dict `template`: the source's normaliser, policy and value replace the fresh ones
  (the optimizer state and step count stay the template's). What a policy file lacks comes from
  the template: the value function; where the critic sees {"state", "privileged_state"} and the
  source's saw the observation alone (a policy file, or a run of the nominal env starting a
  randomized one), the privileged statistics take the source's for the clean observation they
  begin with, and mean 0, std 1 over the same count for the privileged values after it; a
  source run's value function takes those values with zero weights (it starts as it was)."""
  params = dict(template["params"], **init["params"])
  norm, fresh = init["normalizer_params"], template["normalizer_params"]
  if isinstance(fresh["mean"], dict) and not isinstance(norm["mean"], dict):
    n = np.asarray(norm["mean"]).shape[-1]
    extra = fresh["mean"]["privileged_state"].shape[-1] - n
    count = _sample_count(norm["count"])
    fill = {"mean": 0.0, "std": 1.0, "summed_variance": count}
    norm = dict(
      norm,
      **{
        key: {
          "state": norm[key],
          "privileged_state": np.concatenate([norm[key], np.full(extra, fill[key], np.float32)]),
        }
        for key in fill
      },
    )
    if "value" in init["params"]:
      params["value"] = _widen_first_kernel(init["params"]["value"], n, extra)
  if not isinstance(norm["count"], dict) and isinstance(fresh["count"], dict):  # Brax's two uint32 halves
    count = int(norm["count"])
    norm = dict(norm, count={"hi": np.uint32(count >> 32), "lo": np.uint32(count & 0xFFFFFFFF)})
  return dict(template, params=params, normalizer_params=dict(fresh, **norm))


def _sample_count(count) -> float:
  """A normaliser's sample count, which Brax may keep as two uint32 halves {"hi", "lo"}."""
  return float((int(count["hi"]) << 32) + int(count["lo"])) if isinstance(count, dict) else float(count)


def _widen_first_kernel(net: dict, at: int, extra: int) -> dict:
  """A network's parameters whose first layer takes `extra` more inputs from index `at` on, with
  zero weights: the same outputs for the inputs it had, whatever the new ones are."""
  layers = dict(net["params"])
  first = sorted(layers, key=lambda name: int(name.rsplit("_", 1)[-1]))[0]
  kernel = np.asarray(layers[first]["kernel"])
  layers[first] = dict(layers[first], kernel=np.insert(kernel, [at] * extra, 0.0, axis=0))
  return dict(net, params=layers)


def takes_command_after(env, obs_size: int) -> bool:
  """Whether `env`'s observation is one of `obs_size` values followed by the mode command."""
  from tars3d_mjx import modes

  layout = tuple(env.observation_layout)
  n = len(modes.COMMAND_LAYOUT)
  single_frame = env.observation_history_steps == 0  # a history interleaves the command with the frames
  return single_frame and layout[-n:] == modes.COMMAND_LAYOUT and sum(size for _, size in layout[:-n]) == obs_size


def widen_observation(tree: dict, at: int, extra: int) -> dict:
  """A checkpoint's state dict whose networks take `extra` more inputs from index `at` on: zero
  rows in the policy's and value's first kernels, and a normaliser that leaves those inputs as
  they are (mean 0, std 1, their summed variance that of std 1 over the source's count). Where
  the critic sees {"state", "privileged_state"}, both grow at `at`."""
  import copy

  tree = copy.deepcopy(jax.tree_util.tree_map(np.asarray, tree))
  norm = tree["normalizer_params"]
  count = _sample_count(norm["count"])

  def grow(value, fill):
    return np.insert(np.asarray(value), [at] * extra, fill, axis=-1)

  for key, fill in (("mean", 0.0), ("std", 1.0), ("summed_variance", count)):
    value = norm[key]
    norm[key] = {k: grow(v, fill) for k, v in value.items()} if isinstance(value, dict) else grow(value, fill)
  for net in ("policy", "value"):
    if net in tree["params"]:  # a policy file holds no value function
      tree["params"][net] = _widen_first_kernel(tree["params"][net], at, extra)
  return tree


def coordinator_bind(address: str) -> str:
  """The address the coordinator listens on: the host and port given (host:port or [v6]:port)."""
  host, sep, port = address.rpartition(":")
  if not sep or not host or not port.isdigit():
    raise ValueError(f"TARS3D_COORDINATOR = {address!r}: expected HOST:PORT, e.g. localhost:12355")
  return address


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
    raise ValueError(
      f"TARS3D_COORDINATOR is set: also set TARS3D_NUM_PROCESSES and TARS3D_PROCESS_ID to integers ({e})"
    ) from e
  # CPU processes need a collectives backend for cross-process psum (GPUs use NCCL).
  jax.config.update("jax_cpu_collectives_implementation", "gloo")
  # JAX's coordinator listens on every interface ([::]:PORT) unless told otherwise: bind it to
  # the address given, so that localhost:PORT stays on this host.
  jax.distributed.initialize(
    coordinator_address=address, num_processes=n, process_id=i, coordinator_bind_address=coordinator_bind(address)
  )
  return True


def _say(message: str) -> None:
  print(f"[tars3d train] {message}", file=sys.stderr, flush=True)


def train(
  task: str,
  run_dir,
  env_overrides: dict | None = None,
  ppo_overrides: dict | None = None,
  size: str | None = None,
  resume: bool = False,
  progress: bool = True,
  init_from=None,
  compile_cache: bool | str = True,
  first_evaluation_beside: bool = True,
  every_evaluation_beside: bool = False,
  reset_beside: bool = True,
  t_launch: float | None = None,
) -> dict:
  """Train (or resume) a run; returns a summary with the final step and metrics.

  `size`: one of `ppo_config.SIZES`, or None for the backend's default (full on a GPU, small on
  a CPU). `init_from`: a run directory whose latest checkpoint's normaliser, policy and value
  start this new run (e.g. the `roll` policy on the `terrain` task), or an exported policy
  file (`.npz`: its policy and normaliser, a fresh value function); its optimizer and step
  count start fresh. `progress`: the progress bar and the status lines on stderr. `compile_cache`:
  True for JAX's persistent compilation cache in `compat.default_cache_dir()`, a folder, or
  False. `first_evaluation_beside`: Brax's evaluation of the starting policy compiles and runs
  beside the first epoch instead of before it (`compat.evaluations_compiled_once`).
  `every_evaluation_beside`: each later evaluation too runs beside the epoch after it; its row
  and its checkpoint are written when the next evaluation starts (the last one's at the end).
  `reset_beside`: Brax's first reset of the training envs compiles and runs in a thread beside
  the rest of the start-up instead of before it (`compat.first_reset_beside`; the same state).
  `t_launch`: the `time.time()` the run's clock (start-up, `wall_s`) counts from, the process's
  start (timing.json's `clock`: "process"); None: this call ("call"). `tars3d train` passes its
  process's start, so its timings include Python's imports."""
  import tars3d_mjx

  compat.import_mjx()
  compat.check_brax_version()
  compat.enable_compilation_cache(compat.default_cache_dir() if compile_cache is True else compile_cache or None)
  from brax.training.agents.ppo import train as ppo_train

  compat.install()
  clock = "call" if t_launch is None else "process"
  t_launch = time.time() if t_launch is None else t_launch
  if maybe_init_distributed() and jax.default_backend() == "cpu":
    # Gloo opens its cross-process context at the first collective and gives the peers only 30 s
    # to meet there; in Brax's loop process 0 first compiles and runs the evaluator alone, so
    # the other processes would wait longer. Open it now, while all processes are in step.
    from jax.experimental import multihost_utils

    multihost_utils.sync_global_devices("tars3d train: open the collectives")
  is_main = jax.process_index() == 0  # in a multi-host run only process 0 writes files
  say = _say if (progress and is_main) else (lambda message: None)
  run_dir = pathlib.Path(run_dir)
  existed = run_dir.exists()
  try:
    with rundir.RunLock(run_dir) if is_main else contextlib.nullcontext():
      init_tree = None
      if resume and init_from is not None:
        raise ValueError("--init-from starts a new run; a resumed run already has its parameters (drop one of them)")
      if resume:
        ppo_lib.check_resume_overrides(ppo_overrides)
        check_resume_env_overrides(env_overrides)
        run = rundir.read_run_config(run_dir)
        task = run["task"]
        size = run.get("size", "saved")
        ppo_cfg = ml_collections.ConfigDict(rundir.tuples(run["ppo_config"]))
        env = rundir.env_from_run(run, env_overrides)
        env_cfg = env.config
        if ppo_overrides:
          ppo_cfg = apply_overrides(ppo_cfg, ppo_overrides, what="PPO config")
        if (ppo_overrides or env_overrides) and is_main:
          change = {"from_step": (rundir.checkpoint_steps(run_dir) or [0])[-1]}
          if ppo_overrides:
            change["ppo"] = dict(ppo_overrides)
          if env_overrides:
            change["env"] = dict(env_overrides)
          rundir.write_run_config(
            run_dir,
            task,
            env_cfg,
            ppo_cfg,
            resume_overrides=run.get("resume_overrides", []) + [change],
            init_from=run.get("init_from"),
            size=run.get("size"),
          )
      else:
        size = size or ppo_lib.default_size(jax.default_backend())
        env_cfg = tars3d_mjx.default_config(task)
        env_cfg.randomize.enabled = size in ppo_lib.ROBUST_SIZES  # `--set randomize.enabled=...` decides
        env_cfg = apply_overrides(env_cfg, env_overrides, what=f"{task} env config")
        default_ppo = ppo_lib.ppo_config(task, size)
        ppo_cfg = apply_overrides(ppo_lib.ppo_config(task, size), ppo_overrides, what="PPO config")
        if "batch_size" not in (ppo_overrides or {}):
          ppo_lib.fit_batch_to_envs(ppo_cfg, default_ppo)
        env_cfg.episode_length = ppo_cfg.episode_length
        env = tars3d_mjx.make_env(task, config=env_cfg)
        if rundir.checkpoint_steps(run_dir):
          raise FileExistsError(
            f"{run_dir} already holds checkpoints; resume it with --resume {run_dir} or choose another --out"
          )
        init_record = None
        if init_from is not None:
          init_tree, init_record = init_from_source(init_from, env, ppo_cfg, ppo_overrides)
        num_devices = ppo_cfg.max_devices_per_host or jax.local_device_count()
        ppo_lib.check_batch(ppo_cfg, num_devices * jax.process_count())
        run_dir.mkdir(parents=True, exist_ok=True)
        if is_main:
          rundir.write_run_config(run_dir, task, env_cfg, ppo_cfg, init_from=init_record, size=size)

      per_epoch = ppo_lib.steps_per_epoch(ppo_cfg)
      total_epochs = max(ppo_cfg.num_evals - 1, 1)
      total_steps = ppo_lib.total_steps(ppo_cfg)
      resume_tree, done_steps = None, 0
      if resume and rundir.checkpoint_steps(run_dir):
        done_steps, resume_tree = rundir.load_checkpoint_tree(run_dir)
        if is_main:
          rundir.truncate_metrics(run_dir, done_steps)
      elif resume and run.get("init_from"):  # killed before its first checkpoint: start from the source again
        init_from = run["init_from"].get("run") or run["init_from"]["policy"]
        init_tree, _ = init_from_source(init_from, env, ppo_cfg)
      remaining_epochs = total_epochs - done_steps // per_epoch
      if remaining_epochs <= 0:
        return {
          "step": done_steps,
          "total_steps": total_steps,
          "resumed_from": None,
          "metrics": {},
          "run_dir": str(run_dir),
        }

      num_devices = ppo_cfg.max_devices_per_host or jax.local_device_count()
      ppo_lib.check_batch(ppo_cfg, num_devices * jax.process_count())
      device = f"{jax.device_count()} x {jax.devices()[0].device_kind}" if jax.default_backend() != "cpu" else "the CPU"
      layers = "x".join(str(n) for n in ppo_cfg.policy_layers)
      physics = "domain randomization (randomize.*)" if env.config.randomize.enabled else "the nominal robot"
      say(
        f"{task}, {size} config: {ppo_cfg.num_envs} envs, {total_steps:,} env steps in {total_epochs} epochs, "
        f"MLP {layers}, {physics}, on {device}; run directory {run_dir}"
      )
      if resume_tree is not None:
        say(f"resuming from the checkpoint at step {done_steps:,}")
      if size == "tiny":
        say("the tiny config is a smoke test: it compiles and runs, it does not learn to move")
      # timing.json is rewritten as each phase ends: a run stopped by a time limit keeps what it timed.
      session = len(rundir.timing_sessions(run_dir))
      timer = timing.PhaseTimer(
        t_launch, on_end=(lambda s: rundir.write_timing(run_dir, s, session)) if is_main else None, clock=clock
      )
      if needs_critic_warmup(init_tree, ppo_cfg):
        say(
          f"training the fresh value function for {int(ppo_cfg.critic_warmup_steps):,} env steps on the "
          f"policy from {init_from}, the policy held (critic_warmup_steps) ..."
        )
        init_tree, held_speed = critic_warmup(env, ppo_cfg, init_tree, num_devices, ppo_cfg.seed)
        row = timer.end("critic_warmup")
        speed = f"; the held policy evaluates at {held_speed:.3f} m/s" if held_speed is not None else ""
        say(f"critic warm-up done in {row['s']:.0f} s{speed}")
      say("compiling the training and evaluation steps (a minute or two on a CPU) ...")
      logger = _RunLogger(run_dir, total_steps, done_steps, progress, t_launch) if is_main else _NullLogger()
      tap = _StateTap(
        resume_tree, num_devices, init_tree, on_epoch_end=logger.evaluating
      )  # init_tree only where there is no checkpoint
      resumed_step = done_steps
      # Brax's training metrics between evaluations (the bar moving within an epoch) come from a host
      # callback inside the compiled epoch: its pointer is part of the program, so the persistent
      # cache cannot give that program to another process, and every update waits on the host.
      # Worth it only where an epoch takes minutes: the small config on a CPU.
      live_metrics = jax.default_backend() == "cpu" and size != "tiny"

      def policy_params_fn(step, make_policy, params):
        if tap.latest is not None and step > resumed_step:
          timer.end("epoch")  # Brax has waited for the epoch's results to read its step count

      # Brax's evaluation of the starting policy runs beside the first epoch
      # (`compat.evaluations_compiled_once`); its row is written when the next evaluation comes.
      # With `every_evaluation_beside` each evaluation after an epoch runs beside the next epoch:
      # its row, and then the checkpoint of the state it evaluated, are written when the next
      # evaluation starts, the last one's after training.
      first_evaluation, beside, last = [], [], {}

      def row_fields(fields: dict) -> dict:
        """The fields every row carries beside its metrics: devices, processes, resume."""
        extra = {"num_devices": num_devices, "num_processes": jax.process_count(), **fields}
        if tap.resumed is not None:
          extra.update(resumed_from_step=tap.resumed[0], resumed_learning_rate=tap.resumed[1])
        return extra

      def log_evaluation(step: int, metrics: dict, extra: dict, state, at: float | None = None) -> None:
        """An evaluation's row, then the checkpoint of the state it evaluated: a run killed between
        the two resumes from the previous checkpoint, and the rows after that are dropped and logged
        again."""
        check_finite(step, metrics, state.params)
        logger.log(step, metrics, extra, at=at)
        if is_main:
          rundir.save_checkpoint(run_dir, step, state)
        timer.end("checkpoint")

      def log_first_evaluation():
        if first_evaluation:
          first_step, first, fields = first_evaluation.pop()
          logger.log(first_step, first.result(), row_fields(fields), at=first.done_at)

      def finish_beside():
        """The row and checkpoint of the evaluation running beside the epoch, once it is done."""
        if beside:
          step, pending, extra, state = beside.pop()
          last["metrics"] = result = pending.result()
          extra["timing/eval_beside_s"] = pending.done_at - pending.started_at
          log_evaluation(step, result, extra, state, at=pending.done_at)

      def progress_fn(step, metrics):
        starting = step <= resumed_step and (resume_tree is not None or init_tree is not None)
        started = any(p["phase"] == "startup" for p in timer.phases)
        pending = metrics.get(compat.PENDING_EVALUATION)
        if pending is not None and not started:
          timer.end("startup")
          if not starting:  # a resumed (or --init-from) run's first evaluation sees the fresh initial policy
            first_evaluation.append((int(step), pending, timer.pop_fields()))
          logger.started(evaluation_beside=True)
          return
        if pending is not None:  # an evaluation after an epoch, running beside the next epoch
          timer.end("eval")
          log_first_evaluation()
          finish_beside()
          if tap.latest is not None and step > resumed_step:
            beside.append((int(step), pending, row_fields(timer.pop_fields()), tap.unreplicated()))
          return
        evaluation = "eval/episode_reward" in metrics
        if evaluation:
          timer.end("eval" if started else "startup")
          log_first_evaluation()
        if starting:
          logger.started()
          return
        if not evaluation:
          # Brax counts the steps of its training-metrics rows from 0 at each ppo.train call.
          step = int(step) + resumed_step
        extra = row_fields(timer.pop_fields() if evaluation else {})
        if evaluation and tap.latest is not None and step > resumed_step:
          log_evaluation(int(step), metrics, extra, tap.unreplicated())
          return
        logger.log(int(step), metrics, extra)

      try:
        with compat.training_state_hook(tap, first_evaluation_beside, every_evaluation_beside, reset_beside):
          _, params, metrics = ppo_train.train(
            environment=env,
            num_timesteps=remaining_epochs * per_epoch,
            num_evals=remaining_epochs + 1,
            **ppo_lib.ppo_train_kwargs(ppo_cfg, env),
            seed=ppo_cfg.seed + done_steps // per_epoch,  # fresh randomness after a resume
            progress_fn=progress_fn,
            policy_params_fn=policy_params_fn,
            log_training_metrics=live_metrics,
          )
          log_first_evaluation()
          finish_beside()
          if compat.PENDING_EVALUATION in metrics:
            metrics = last.get("metrics") or metrics[compat.PENDING_EVALUATION].result()
      finally:
        logger.close()
        timer.close()
      steps = rundir.checkpoint_steps(run_dir)
      times = timer.finish()
      if is_main:
        rundir.write_timing(run_dir, times, session)
      return {
        "step": steps[-1] if steps else 0,
        "total_steps": total_steps,
        "resumed_from": tap.resumed,
        "initialised_from": tap.initialised and init_from,
        "run_dir": str(run_dir),
        "wall_s": time.time() - t_launch,
        "last_eval": logger.last_eval,
        "timing": times,
        "metrics": {k: float(np.asarray(v)) for k, v in metrics.items()},
      }

  except BaseException:
    if is_main and not existed and not (run_dir / rundir.CONFIG_FILE).is_file():
      shutil.rmtree(run_dir, ignore_errors=True)  # a new run that failed before it began: nothing left behind
    raise


class NonFiniteTraining(ValueError):
  """A loss, reward term or parameter went non-finite: training stops before it is checkpointed.
  (A ValueError: what leads there is a setting, a reward weight or a PPO value.)"""


def check_finite(step: int, metrics: dict, params) -> None:
  """Raise NonFiniteTraining naming the first non-finite training or evaluation metric (losses,
  reward terms) or parameter array at `step`."""
  for name in sorted(metrics):
    if (name.startswith("training/") or name.startswith("eval/")) and np.size(metrics[name]) == 1:
      if not np.isfinite(float(np.asarray(metrics[name]))):
        raise NonFiniteTraining(
          f"{name} is {float(np.asarray(metrics[name]))} at step {step:,}: training stopped before "
          f"checkpointing it (the last checkpoint is the one before); check the reward weights and --ppo settings"
        )
  for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
    if not np.all(np.isfinite(np.asarray(leaf))):
      raise NonFiniteTraining(
        f"parameter {jax.tree_util.keystr(path)} is non-finite at step {step:,}: training stopped before "
        f"checkpointing it; check the reward weights and --ppo settings"
      )


def mean_eval_speed(metrics: dict) -> float | None:
  """Mean forward speed per alive step (m/s) of a Brax evaluation: Brax sums the env's
  per-step `forward_speed` over each episode, so the sum is divided by the episode length."""
  total = metrics.get("eval/episode_forward_speed")
  if total is None:
    return None
  return float(total) / max(float(metrics.get("eval/avg_episode_length", 1.0)), 1.0)


class _NullLogger:
  """The logger of a multi-host run's non-zero processes: process 0 logs for all."""

  last_eval = None

  def log(self, *args, **kwargs) -> None:
    pass

  def started(self, **kwargs) -> None:
    pass

  def evaluating(self) -> None:
    pass

  def close(self) -> None:
    pass


class _RunLogger:
  """Progress bar, status lines, metrics.jsonl and TensorBoard scalars for one run."""

  def __init__(self, run_dir: pathlib.Path, total: int, initial: int, progress: bool, t_launch: float):
    from tqdm.auto import tqdm

    self._jsonl = open(run_dir / rundir.METRICS_FILE, "a")
    self._progress = progress
    self._bar = tqdm(
      total=total,
      initial=initial,
      unit="step",
      unit_scale=True,
      disable=not progress,
      dynamic_ncols=True,
      file=sys.stderr,
    )
    self._last = initial
    self._t0 = t_launch
    self._started = False
    self.last_eval = None
    try:
      from tensorboardX import SummaryWriter

      self._tb = SummaryWriter(str(run_dir / "tb"))
    except ImportError:  # TensorBoard is optional: metrics.jsonl has everything
      self._tb = None

  def started(self, evaluation_beside: bool = False) -> None:
    if not self._started and self._progress:
      self._bar.write(
        f"[tars3d train] compiled in {time.time() - self._t0:.0f} s; training, the starting policy's evaluation beside"
        if evaluation_beside
        else f"[tars3d train] compiled and evaluated the starting policy in {time.time() - self._t0:.0f} s; training"
      )
    self._started = True

  def evaluating(self) -> None:
    self._bar.set_postfix_str("evaluating")

  def log(self, step: int, metrics: dict[str, Any], extra: dict, at: float | None = None) -> None:
    """One metrics row; `at`: when its values were measured (time.time()), if not now."""
    scalars = {k: float(np.asarray(v)) for k, v in metrics.items() if np.size(v) == 1}
    speed = mean_eval_speed(scalars)
    if speed is not None:
      scalars["eval/mean_forward_speed_m_s"] = speed
    record = {"step": step, "wall_s": (time.time() if at is None else at) - self._t0, **scalars, **extra}
    line = json.dumps(record) + "\n"
    if rundir.fault_pause_at("metrics", step):
      self._jsonl.write(line[: len(line) // 2])
      self._jsonl.flush()
      rundir.fault_pause()
    self._jsonl.write(line)
    self._jsonl.flush()
    if self._tb is not None:
      for k, v in scalars.items():
        self._tb.add_scalar(k, v, step)
      self._tb.flush()
    if speed is not None:
      self.last_eval = record
      if self._progress:
        if not self._started:
          self.started()
        else:
          length = scalars.get("eval/avg_episode_length", 0.0)
          self._bar.write(
            f"[tars3d train] step {step:,} ({record['wall_s']:.0f} s): evaluation {speed:.3f} m/s, "
            f"episodes {length:.0f} steps long, reward {scalars.get('eval/episode_reward', 0.0):.4g}"
          )
      self._started = True
    self._bar.update(max(step - self._last, 0))
    self._last = max(step, self._last)
    post = {"m/s": speed, "sps": scalars.get("training/sps")}
    self._bar.set_postfix({k: f"{v:.3g}" for k, v in post.items() if v is not None})

  def close(self) -> None:
    self._bar.close()
    self._jsonl.close()
    if self._tb is not None:
      self._tb.close()
