"""`tars3d distill`: one transform policy from the two single-mode policies, by DAgger.

The mode expert (`mode_expert`) answers every transform observation with the action of the
policy made for its command:
  walk command                   the walk policy (`policies/walk.npz`)
  roll command, outer hips folded past `modes.ROLL_FOLD`
                                 the roll policy (`policies/roll.npz`) on the observation it was
                                 trained with (up_proj is the axle's: the cosine of its tilt), the
                                 outer hips held at the fold, as the roll env locks them
  roll command, not yet folded   the fold pose: `constants.ROLL_HIPS_RAD`, slides centred. Folding
                                 with the roll policy's inner hip and slides running tips the
                                 block over sideways (`benchmarks/mode_expert.py` measures both)
Every branch reads only the observation, so one network can learn the whole expert.

The student, an MLP of the walk policy's shape on the transform observation, is regressed on the
expert's actions over the states that a mixture of expert and student visits: DAgger (Ross et
al. 2011), the expert acting with probability beta = 0.5 ** round, every round's samples kept.
Commands switch at random times (the transform env's `command.hold_s`). Its standard deviations,
which PPO starts exploring with, are one per joint for every state (`with_constant_std`). The
result is an exported policy file: run it with `tars3d run --policy ... --mode-schedule`, or
fine-tune it with `tars3d train --task transform --init-from` it (the critic warm-up first).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from tars3d_mjx import constants as c
from tars3d_mjx import modes
from tars3d_mjx.observation import OBS_SIZE, OBS_SLICES
from tars3d_mjx.runtime.policy import Policy, network_output
from tars3d_mjx.spec import check_same_action_mapping


@dataclasses.dataclass(frozen=True)
class DistillConfig:
  envs: int = 256  # parallel episodes per round
  seconds: float = 10.0  # episode length of the rounds' rollouts
  rounds: int = 4  # DAgger rounds; the expert acts with probability 0.5 ** round
  updates: int = 8000  # gradient steps after each round, on all samples so far
  batch: int = 1024
  learning_rate: float = 1e-3  # Adam's, cosine-decayed to a tenth over each round's updates
  # The student's standard deviations are one per joint, the same in every state: the median of
  # the expert's over the samples, at least `min_std`. Learned state by state from the expert,
  # they collapse toward Brax's floor (1e-3) off its path and where an expert never needed to
  # explore; PPO's first update from such a student moves it so far by its KL that the
  # KL-adaptive learning rate falls to zero.
  min_std: float = 0.05
  eval_episodes: int = 64  # per round, on the walk -> roll -> walk -> roll schedule (0: none)
  eval_seconds: float = 20.0
  seed: int = 0

  def __post_init__(self):
    for key in ("envs", "rounds", "updates", "batch"):
      if getattr(self, key) < 1:
        raise ValueError(f"{key} = {getattr(self, key)} must be >= 1")
    for key in ("seconds", "learning_rate", "eval_seconds"):
      if not getattr(self, key) > 0:
        raise ValueError(f"{key} = {getattr(self, key)} must be > 0")
    for key in ("eval_episodes", "min_std"):
      if getattr(self, key) < 0:
        raise ValueError(f"{key} = {getattr(self, key)} must be >= 0")


def _layers(policy: Policy) -> tuple:
  return tuple((jnp.asarray(k), jnp.asarray(b)) for k, b in zip(policy.kernels, policy.biases))


def _action_of(angle, low, high):
  """The action in [-1, 1] whose target is `angle` (inverse of `actions.action_to_target`)."""
  return 2.0 * (angle - low) / (high - low) - 1.0


def _check_expert(policy: Policy, task: str, where) -> None:
  """A ValueError unless `policy` is a single-mode policy of `task` (walk: the legs' up
  projection, no lock; roll: the axle's, the outer hips locked)."""
  up_kind, locked = ("axle", set(modes.OUTER_HIPS)) if task == "roll" else ("legs", set())
  if policy.spec.takes_command:
    raise ValueError(f"{where}: a commanded policy; the {task} expert must be a single-mode {task} policy")
  if policy.spec.obs_history_steps:
    raise ValueError(
      f"{where}: a policy of {policy.spec.obs_history_steps} earlier observation(s); the {task} expert reads the "
      "current observation alone (obs.history_steps=0)"
    )
  theirs = {int(i) for i in np.flatnonzero(policy.spec.locked_mask)}
  if policy.spec.up_kind != up_kind or theirs != locked:
    raise ValueError(
      f"{where}: a policy of up_kind {policy.spec.up_kind!r} locking joints {sorted(theirs)}; the {task} "
      f"expert must be one of up_kind {up_kind!r} locking {sorted(locked)} (the {task} env's)"
    )


FOLDS = ("pose", "roll_policy")


def mode_expert(walk: Policy, roll: Policy, env, fold: str = "pose"):
  """`expert(obs) -> (action [..., 7], scale output [..., 7])` for transform observations: the
  branch of the module docstring per command and pose. The scale outputs (Brax's pre-softplus
  standard deviations) are the acting policy's; the outer hips' under roll are the walk
  policy's, since the roll policy never drove them. `fold="roll_policy"` folds with the roll
  policy driving the inner hip and slides (the outer hips sent to the fold), for comparison."""
  if fold not in FOLDS:
    raise ValueError(f"fold {fold!r}; valid: {', '.join(FOLDS)}")
  spec = env.task_spec
  for policy, task in ((walk, "walk"), (roll, "roll")):
    check_same_action_mapping(policy.spec, spec, f"the {task} expert", "the transform env's")
  low, high = np.asarray(spec.ctrl_low), np.asarray(spec.ctrl_high)
  fold_pose = jnp.asarray(_action_of(np.array(list(c.ROLL_HIPS_RAD) + [0.0] * len(c.SLIDE_JOINTS)), low, high))
  outer = np.zeros(len(low), bool)
  outer[list(modes.OUTER_HIPS)] = True
  outer = jnp.asarray(outer)
  walk_net = (jnp.asarray(walk.obs_mean), jnp.asarray(walk.obs_std), _layers(walk))
  roll_net = (jnp.asarray(roll.obs_mean), jnp.asarray(roll.obs_std), _layers(roll))
  n = walk.action_size
  pos, half_range = OBS_SLICES["dof_pos"], jnp.asarray((high - low) / 2.0)
  centre = jnp.asarray((high + low) / 2.0)

  def expert(obs):
    base = obs[..., :OBS_SIZE]
    roll_cmd = obs[..., OBS_SIZE] > 0  # modes.command_vector: +1 roll, -1 walk
    w = network_output(jnp, base, *walk_net)
    axle_up = jnp.cos(base[..., OBS_SLICES["roll"]])  # observation.up_projection_axle
    r = network_output(jnp, base.at[..., OBS_SLICES["up_proj"]].set(axle_up), *roll_net)
    a_walk, a_roll = jnp.tanh(w[..., :n]), jnp.tanh(r[..., :n])
    a_roll = jnp.where(outer, fold_pose, a_roll)
    hips = (base[..., pos] * half_range + centre)[..., : len(c.HIP_JOINTS)]
    folded = modes.performed(jnp, hips) == modes.ROLL
    if fold == "pose":
      a_roll = jnp.where(folded[..., None], a_roll, fold_pose)
    s_roll = jnp.where(outer, w[..., n:], r[..., n:])
    action = jnp.where(roll_cmd[..., None], a_roll, a_walk)
    scale = jnp.where(roll_cmd[..., None], s_roll, w[..., n:])
    return action, scale

  return expert


def init_student(key, sizes: tuple) -> tuple:
  """Fresh MLP layers [(kernel, bias)] for `sizes` (inputs, hidden..., outputs): LeCun-uniform
  kernels (Brax's MLP default), zero biases."""
  layers = []
  for k, (fan_in, fan_out) in zip(jax.random.split(key, len(sizes) - 1), zip(sizes[:-1], sizes[1:])):
    limit = math.sqrt(3.0 / fan_in)
    layers.append((jax.random.uniform(k, (fan_in, fan_out), jnp.float32, -limit, limit), jnp.zeros(fan_out)))
  return tuple(layers)


def student_loss(layers, norm, obs, action, weight):
  """Weighted mean squared error of the student's action (tanh of its loc outputs) against the
  expert's, summed over the joints."""
  out = network_output(jnp, obs, *norm, layers)
  err = jnp.sum((jnp.tanh(out[..., : action.shape[-1]]) - action) ** 2, -1)
  return jnp.sum(err * weight) / jnp.maximum(jnp.sum(weight), 1.0)


def student_std(scale_outputs, min_std: float) -> np.ndarray:
  """[actions] the student's standard deviation per joint from the expert's scale outputs
  [samples, actions] (Brax's pre-softplus values): their median std, at least `min_std`."""
  std = np.log1p(np.exp(-np.abs(scale_outputs))) + np.maximum(scale_outputs, 0.0)  # a stable softplus
  return np.maximum(np.median(std, axis=0), min_std).astype(np.float32)


def with_constant_std(layers, std) -> tuple:
  """`layers` whose scale outputs are `std` (through Brax's softplus) in every state: the last
  layer's scale columns get zero weights and the inverse softplus of `std` as biases."""
  *hidden, (kernel, bias) = layers
  kernel, bias = np.array(kernel), np.array(bias)
  n = kernel.shape[1] // 2
  std = np.asarray(std, np.float64)
  kernel[:, n:] = 0.0
  bias[n:] = std + np.log(-np.expm1(-std))  # log(expm1(std)), stable for small and large std
  return tuple(hidden) + ((kernel, bias),)


def _collect_fn(env, expert, envs: int, steps: int):
  """jit(layers, norm, beta, rng) -> (obs, expert action, expert scale, alive) [steps, envs, ...]:
  one round's rollout, each step's action the expert's with probability beta, else the student's."""
  n = env.action_size

  def collect(layers, norm, beta, rng):
    k_reset, k_run = jax.random.split(rng)
    state = jax.vmap(env.reset)(jax.random.split(k_reset, envs))

    def body(carry, _):
      s, key, alive = carry
      key, k = jax.random.split(key)
      obs = env.policy_obs(s.obs)
      a_exp, s_exp = expert(obs)
      a_student = jnp.tanh(network_output(jnp, obs, *norm, layers)[..., :n])
      act = jnp.where((jax.random.uniform(k, (envs,)) < beta)[:, None], a_exp, a_student)
      s = jax.vmap(env.step)(s, act)
      return (s, key, alive & (s.done == 0)), (obs, a_exp, s_exp, alive)

    alive0 = jnp.ones(envs, bool)
    return jax.lax.scan(body, (state, k_run, alive0), None, length=steps)[1]

  return jax.jit(collect)


def _round_schedule(learning_rate: float, updates: int):
  """The learning rate at Adam's step count: from `learning_rate` down to a tenth of it by
  cosine over each round's `updates`, then up again for the next round's new samples."""

  def rate(count):
    phase = jnp.mod(count, updates) / updates
    return learning_rate * (0.1 + 0.45 * (1.0 + jnp.cos(jnp.pi * phase)))

  return rate


def _fit_fn(optimizer, updates: int, batch: int):
  """jit(layers, opt_state, norm, buffer, count, rng) -> (layers, opt_state, first and last
  minibatch loss): `updates` Adam steps on minibatches drawn from the first `count` samples of a
  fixed-size buffer (one program for every round)."""

  def fit(layers, opt_state, norm, buffer, count, rng):
    obs, action = buffer

    def body(carry, key):
      layers, opt_state = carry
      idx = jax.random.randint(key, (batch,), 0, count)
      loss, grads = jax.value_and_grad(student_loss)(layers, norm, obs[idx], action[idx], jnp.ones(batch))
      step, opt_state = optimizer.update(grads, opt_state, layers)
      return (jax.tree_util.tree_map(lambda p, u: p + u, layers, step), opt_state), loss

    (layers, opt_state), losses = jax.lax.scan(body, (layers, opt_state), jax.random.split(rng, updates))
    return layers, opt_state, losses[0], losses[-1]

  return jax.jit(fit)


def policy_arrays(env, layers, obs_mean, obs_std, checksum: str) -> dict:
  """The policy file's entries for the student (`export.export_arrays` of its layers)."""
  from tars3d_mjx.export import export_arrays

  params = {
    "params": {f"hidden_{i}": {"kernel": np.asarray(k), "bias": np.asarray(b)} for i, (k, b) in enumerate(layers)}
  }
  return export_arrays(env, (SimpleNamespace(mean=obs_mean, std=obs_std), params, None), checksum)


def distill(
  walk_path,
  roll_path,
  out_path,
  cfg: DistillConfig = DistillConfig(),
  env_overrides: dict | None = None,
  progress: bool = True,
  log=print,
) -> dict:
  """DAgger from the mode expert into one transform policy, written to `out_path` (atomically)
  after every round; returns the record: config, expert checksums, per round the samples, the
  loss before and after its updates, the student's and (round 0) the expert's schedule metrics."""
  import optax
  from tqdm.auto import tqdm

  from tars3d_mjx import evaluate as ev
  from tars3d_mjx.envs import make_env
  from tars3d_mjx.io import atomic_write_bytes

  t_start = time.perf_counter()
  walk, roll = Policy.load(walk_path), Policy.load(roll_path)
  _check_expert(walk, "walk", walk_path)
  _check_expert(roll, "roll", roll_path)
  env = make_env("transform", env_overrides)
  expert = mode_expert(walk, roll, env)
  eval_env = make_env("transform", dict(env_overrides or {}, **{"command.schedule": ev.TRANSFORM_SCHEDULE}))
  steps = int(round(cfg.seconds / env.dt))
  obs_size, n = env.policy_observation_size, env.action_size
  sizes = (obs_size,) + tuple(int(k.shape[1]) for k in walk.kernels[:-1]) + (2 * n,)
  checksum = hashlib.sha256(
    json.dumps([walk.source_checksum, roll.source_checksum, dataclasses.asdict(cfg)], sort_keys=True).encode()
  ).hexdigest()

  key = jax.random.PRNGKey(cfg.seed)
  key, k_init = jax.random.split(key)
  layers = init_student(k_init, sizes)
  optimizer = optax.adam(_round_schedule(cfg.learning_rate, cfg.updates))
  opt_state = optimizer.init(layers)
  collect = _collect_fn(env, expert, cfg.envs, steps)
  fit = _fit_fn(optimizer, cfg.updates, cfg.batch)
  capacity = cfg.rounds * cfg.envs * steps
  buffer = [
    np.zeros((capacity, obs_size), np.float32),
    np.zeros((capacity, n), np.float32),
    np.zeros((capacity, n), np.float32),
  ]
  count, norm = 0, None
  record = {
    "walk_policy": str(walk_path),
    "roll_policy": str(roll_path),
    "walk_checksum": walk.source_checksum,
    "roll_checksum": roll.source_checksum,
    "config": dataclasses.asdict(cfg),
    "env_overrides": dict(env_overrides or {}),
    "network": list(sizes),
    "rounds": [],
  }

  def schedule_metrics(policy_fn):
    return ev.transform_metrics(eval_env, policy_fn, cfg.eval_episodes, cfg.eval_seconds, seed=cfg.seed + 1)

  if cfg.eval_episodes:
    log("evaluating the mode expert on the walk -> roll -> walk -> roll schedule ...")
    record["expert"] = schedule_metrics(lambda obs: expert(eval_env.policy_obs(obs))[0])
    log(f"  expert: {_describe(record['expert'])}")
  bar = tqdm(total=cfg.rounds, desc="DAgger rounds", disable=not progress)
  for r in range(cfg.rounds):
    beta = 0.5**r
    key, k_run, k_fit = jax.random.split(key, 3)
    # Round 0's expert acts alone (beta 1): the student's normaliser comes from its samples.
    identity = (jnp.zeros(obs_size), jnp.ones(obs_size))
    obs, a_exp, s_exp, alive = (np.asarray(x) for x in collect(layers, norm or identity, beta, k_run))
    keep = alive.reshape(-1)
    new = int(keep.sum())
    for dst, src in zip(buffer, (obs, a_exp, s_exp)):
      dst[count : count + new] = src.reshape(-1, src.shape[-1])[keep]
    count += new
    if norm is None:
      seen = buffer[0][:count]
      norm = (jnp.asarray(seen.mean(0)), jnp.asarray(np.maximum(seen.std(0), 1e-2)))
    layers, opt_state, first, last = fit(
      layers, opt_state, norm, tuple(jnp.asarray(b) for b in buffer[:2]), count, k_fit
    )
    std = student_std(buffer[2][:count], cfg.min_std)
    row = {
      "round": r,
      "beta": beta,
      "samples": new,
      "samples_total": count,
      "loss_first": float(first),
      "loss_last": float(last),
      "std": std.tolist(),
    }
    exported = with_constant_std(layers, std)
    arrays = policy_arrays(env, exported, np.asarray(norm[0]), np.asarray(norm[1]), checksum)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(out_path, buf.getvalue())
    if cfg.eval_episodes:
      student = ev.exported_policy(out_path, eval_env)
      row["student"] = schedule_metrics(student)
      log(f"  round {r}: loss {row['loss_first']:.4f} -> {row['loss_last']:.4f}; student: {_describe(row['student'])}")
    record["rounds"].append(row)
    bar.update(1)
  bar.close()
  record["env_steps"] = cfg.rounds * cfg.envs * steps  # simulated in the rounds (evaluations aside)
  record["wall_s"] = time.perf_counter() - t_start
  return record


def _describe(m: dict) -> str:
  t = m["transitions"]
  parts = [f"falls {m['fall_rate']:.0%}", f"commanded mode performed {m['performed_commanded_share']:.0%}"]
  for direction in ("walk->roll", "roll->walk"):
    if direction in t:
      median = t[direction]["median_time_s"]
      parts.append(
        f"{direction} {t[direction]['success_rate']:.0%}"
        + (f" in {median:.2f} s" if median is not None else "")
        + f", held {t[direction]['held_rate']:.0%}"
      )
  speeds = ", ".join(f"{k} {v:.2f} m/s" for k, v in m["speed_by_mode_m_s"].items())
  return "; ".join(parts) + (f"; {speeds}" if speeds else "")
