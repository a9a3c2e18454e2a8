"""PPO settings: the config of each size, the checks that run before compiling, and the one
mapping from a config onto Brax's `ppo.train` arguments (training and the benchmarks share it).

Sizes:
  full   the paper's setup for a GPU: MLP [400, 200, 100]; roll 8192 envs and 40M steps, the other
         tasks 2048 envs
  small  the CPU default: 256 envs and a half-width network, rolls in about 20 minutes on 2 cores
  tiny   a smoke config (8 envs, a few hundred steps) for tests: it compiles and runs, it does not learn
"""

from __future__ import annotations

import functools
import math

import ml_collections

SIZES = ("full", "small", "tiny")
NETWORK_LAYERS = (400, 200, 100)  # the paper's MLP, ELU, for policy and value
SMALL_NETWORK_LAYERS = (200, 100, 50)  # the paper's shape at half width: 3x fewer multiply-adds per sample


def ppo_config(task: str, size: str = "full") -> ml_collections.ConfigDict:
  """PPO settings for `task` at `size` (one of SIZES); a fresh ConfigDict each call."""
  if size not in SIZES:
    raise ValueError(f"unknown config size {size!r}; valid sizes: {', '.join(SIZES)}")
  # The full config makes 32 gradient steps (8 minibatches x 4 passes) per 41k samples (one
  # 20-step unroll of 2048 envs): the setting behind the GPU roll figures of benchmarks/RESULTS.md.
  # Brax's evaluation is 1000 sequential steps, hence few evaluations.
  cfg = ml_collections.ConfigDict(
    {
      "num_timesteps": 50_000_000,
      "num_envs": 2048,
      "num_evals": 6,
      "num_eval_envs": 64,
      "episode_length": 1000,
      "unroll_length": 20,
      "batch_size": 256,
      "num_minibatches": 8,
      "num_updates_per_batch": 4,
      "learning_rate": 3e-4,
      "entropy_cost": 5e-3,
      "discounting": 0.97,
      "reward_scaling": 1.0,
      "gae_lambda": 0.95,
      "clipping_epsilon": 0.2,
      "max_grad_norm": 1.0,
      "normalize_observations": True,
      "learning_rate_schedule": "ADAPTIVE_KL",
      "desired_kl": 0.01,
      "policy_layers": NETWORK_LAYERS,
      "value_layers": NETWORK_LAYERS,
      "max_devices_per_host": 0,  # 0: every local device
      "seed": 0,
      # A run started from an exported policy (`--init-from POLICY.npz`) has a trained policy and
      # a fresh value function: PPO's first updates, on advantages from a critic that knows
      # nothing, move the policy away from what it could do. These env steps train the critic
      # alone first, the policy held (`critic_warmup`). Not a Brax setting.
      "critic_warmup_steps": 2_000_000,
    }
  )
  if task == "roll" and size == "full":
    # 8192 envs in minibatches of 1024, 8 epochs of 5.08M env steps: on one H100 an epoch takes
    # 4.8 s against 22 s for 10M steps at 2048 envs (benchmarks/RESULTS.md, "Time to a rolling
    # policy").
    # The desired KL at 0.02, twice the others': the adaptive learning rate takes larger steps,
    # and on one H200 seeds 0-2 were at 0.43 m/s after 20.3M steps against 0.36 with 0.01; seed 0
    # with a warm cache reached 0.5 m/s at 30.5M steps (86.5 s) against 40.6M (97.7 s), and seed 10
    # at 35.6M against 40.6M; 0.04 fell behind after 20M steps (RESULTS, "Time to a rolling policy
    # on NVIDIA H200 with the desired KL at 0.02", "PPO settings and learning per sample").
    cfg.update({"num_envs": 8192, "batch_size": 1024, "num_timesteps": 40_000_000, "num_evals": 9, "desired_kl": 0.02})
  if task == "walk":
    # A longer horizon: with 0.97 walk policies learn to move but fall (the shipped walk policy,
    # policies/walk.md, trained with 0.99 from the start).
    cfg.update({"num_timesteps": 70_000_000, "num_evals": 8, "discounting": 0.99})
  if task == "transform":
    # Two gaits and the folds between them in one policy: the walk's horizon, more samples.
    cfg.update({"num_timesteps": 150_000_000, "num_evals": 11, "discounting": 0.99})
  if size == "small":
    # 256 envs, each update one 20-step unroll of every env in 4 minibatches of 64 envs: 16
    # gradient steps per 5k samples, 4x the full config's per sample at the same network cost
    # per sample (4 passes). The half-width network: on 2 CPU cores the [400, 200, 100] update
    # costs about as much as the physics. Few evaluations: each is 1000 sequential steps. Four
    # epochs of 1M steps: about 15 minutes on 2 cores, a roll at about 0.42 m/s.
    # Figures: benchmarks/RESULTS.md, "Roll on 2 CPU cores".
    cfg.update(
      {
        "num_envs": 256,
        "batch_size": 64,
        "num_minibatches": 4,
        "num_timesteps": 4_000_000,
        "num_evals": 5,
        "num_eval_envs": 16,
        "policy_layers": SMALL_NETWORK_LAYERS,
        "value_layers": SMALL_NETWORK_LAYERS,
        "critic_warmup_steps": 300_000,
      }
    )
  if size == "tiny":
    cfg.update(
      {
        "num_timesteps": 2 * 8 * 10 * 2,
        "num_envs": 8,
        "num_evals": 3,
        "num_eval_envs": 4,
        "episode_length": 50,
        "unroll_length": 10,
        "batch_size": 8,
        "num_minibatches": 2,
        "num_updates_per_batch": 1,
        "policy_layers": (32, 32),
        "value_layers": (32, 32),
        "critic_warmup_steps": 160,
      }
    )
  return cfg


def default_size(backend: str) -> str:
  """The size `--size auto` picks: full on an accelerator, small on a CPU."""
  return "small" if backend == "cpu" else "full"


# PPO settings a resumed run may change: none changes a shape in the saved state or the epoch
# length (num_timesteps, num_envs, batch sizes, networks would). E.g. a run trained with a short
# horizon that moves but falls, continued with discounting 0.99 so that it learns not to.
RESUME_PPO_KEYS = (
  "discounting",
  "entropy_cost",
  "gae_lambda",
  "clipping_epsilon",
  "desired_kl",
  "max_grad_norm",
  "reward_scaling",
)


def check_resume_overrides(overrides) -> None:
  bad = sorted(set(overrides or {}) - set(RESUME_PPO_KEYS))
  if bad:
    raise ValueError(
      f"PPO settings {', '.join(bad)} cannot change on resume (they change the saved state's "
      f"shapes or the epoch length); those that can: {', '.join(RESUME_PPO_KEYS)}"
    )


def check_batch(cfg, num_devices: int = 1) -> None:
  """Fail before compilation where Brax's PPO would assert: each update is a whole number of
  unrolls of all envs, and the envs split evenly over the devices."""
  for key in (
    "num_envs",
    "batch_size",
    "num_minibatches",
    "unroll_length",
    "num_timesteps",
    "episode_length",
    "num_eval_envs",
  ):
    if cfg[key] < 1:
      raise ValueError(f"PPO config: {key} = {cfg[key]} must be at least 1")
  if cfg.num_evals < 2:
    raise ValueError(f"PPO config: num_evals = {cfg.num_evals} must be at least 2 (one before training, one after)")
  samples = cfg.batch_size * cfg.num_minibatches
  if samples % cfg.num_envs:
    raise ValueError(
      f"PPO config: batch_size x num_minibatches = {cfg.batch_size} x {cfg.num_minibatches} = {samples} "
      f"is not a multiple of num_envs = {cfg.num_envs}; e.g. batch_size={max(cfg.num_envs // cfg.num_minibatches, 1)} "
      f"gives one {cfg.unroll_length}-step unroll of every env per update"
    )
  if cfg.num_envs % num_devices:
    raise ValueError(f"PPO config: num_envs = {cfg.num_envs} does not split over {num_devices} devices")


def fit_batch_to_envs(cfg, default) -> None:
  """With `num_envs` changed from the config `default`'s and `batch_size` left to its default,
  keep the default's shape: each update as many unrolls of every env, in `num_minibatches`
  minibatches (the full roll config, one unroll of 8192 envs in 1024 x 8: 2048 envs give 256 x 8).
  An env count that does not divide into that shape keeps the batch (check_batch names a fit)."""
  samples = default.batch_size * default.num_minibatches * cfg.num_envs
  if samples % (default.num_envs * cfg.num_minibatches) == 0:
    cfg.batch_size = samples // (default.num_envs * cfg.num_minibatches)


def steps_per_epoch(cfg) -> int:
  """Env steps Brax runs between two evaluations for PPO config `cfg`."""
  per_step = cfg.batch_size * cfg.unroll_length * cfg.num_minibatches
  epochs = max(cfg.num_evals - 1, 1)
  return int(math.ceil(cfg.num_timesteps / (epochs * per_step))) * per_step


def total_steps(cfg) -> int:
  """Env steps of a whole run of PPO config `cfg`: its epochs of `steps_per_epoch`."""
  return steps_per_epoch(cfg) * max(cfg.num_evals - 1, 1)


def make_network_factory(cfg, privileged_critic: bool = False, hold_policy: bool = False):
  """Brax's PPO networks of a PPO config. `privileged_critic`: the env's observations are
  {"state", "privileged_state"} (an asymmetric actor-critic: the policy reads "state", the
  value function "privileged_state"). `hold_policy`: the policy's parameters get no gradient
  (PPO's updates train the value function alone; Adam moves a parameter of zero gradient by
  nothing)."""
  from brax.training import networks as brax_networks
  from brax.training.agents.ppo import networks as ppo_networks
  import flax.linen as nn
  import jax

  made = functools.partial(
    ppo_networks.make_ppo_networks,
    policy_hidden_layer_sizes=tuple(cfg.policy_layers),
    value_hidden_layer_sizes=tuple(cfg.value_layers),
    activation=nn.elu,
    policy_obs_key="state",
    value_obs_key="privileged_state" if privileged_critic else "state",
  )

  def make(*args, **kwargs):
    # Brax initialises the networks eagerly, outside any jit: Flax's initialisers then run op by
    # op, each an XLA program of its own (about 40 for the two MLPs; on a GPU each is a
    # compilation). Jitted, each network's init is one program, with the same parameters.
    networks = made(*args, **kwargs)
    jitted = lambda net: brax_networks.FeedForwardNetwork(init=jax.jit(net.init), apply=net.apply)
    return networks.replace(
      policy_network=jitted(networks.policy_network), value_network=jitted(networks.value_network)
    )

  if not hold_policy:
    return make

  def make_held(*args, **kwargs):
    networks = make(*args, **kwargs)
    policy = networks.policy_network
    held = brax_networks.FeedForwardNetwork(
      init=policy.init,
      apply=lambda normalizer, params, obs: policy.apply(normalizer, jax.lax.stop_gradient(params), obs),
    )
    return networks.replace(policy_network=held)

  return make_held


# Config sizes whose runs train with domain randomization (the env's `randomize` robust profile)
# unless `randomize.enabled` is set: the full (GPU) config. The small CPU config and the tiny
# smoke config train the nominal env, where 20 CPU minutes go furthest.
ROBUST_SIZES = ("full",)


def ppo_train_kwargs(cfg, env=None, hold_policy: bool = False) -> dict:
  """Brax `ppo.train` keyword arguments from a PPO config: everything but the env, the step
  budget, the callbacks and the seed, which the caller sets. With `env`, also its domain
  randomization, the critic's observation key and, for a TARS3D env, its training wrappers
  (`envs.wrappers.wrap`). `hold_policy`: the critic warm-up's networks
  (`make_network_factory`)."""
  privileged = bool(env is not None and getattr(env, "privileged_critic", False))
  extra = {}
  randomization_fn = env.randomization_fn() if env is not None else None
  if randomization_fn is not None:
    extra["randomization_fn"] = randomization_fn
  from tars3d_mjx.envs import wrappers

  if env is not None and wrappers.state_fields(env):
    extra["wrap_env_fn"] = wrappers.wrap  # the auto-reset restores only the physics state
  return dict(
    **extra,
    episode_length=cfg.episode_length,
    num_envs=cfg.num_envs,
    num_eval_envs=cfg.num_eval_envs,
    unroll_length=cfg.unroll_length,
    batch_size=cfg.batch_size,
    num_minibatches=cfg.num_minibatches,
    num_updates_per_batch=cfg.num_updates_per_batch,
    learning_rate=cfg.learning_rate,
    entropy_cost=cfg.entropy_cost,
    discounting=cfg.discounting,
    reward_scaling=cfg.reward_scaling,
    gae_lambda=cfg.gae_lambda,
    clipping_epsilon=cfg.clipping_epsilon,
    max_grad_norm=cfg.max_grad_norm,
    normalize_observations=cfg.normalize_observations,
    learning_rate_schedule=cfg.learning_rate_schedule,
    desired_kl=cfg.desired_kl,
    max_devices_per_host=cfg.max_devices_per_host or None,
    network_factory=make_network_factory(cfg, privileged, hold_policy),
  )
