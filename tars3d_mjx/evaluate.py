"""`tars3d eval`: deterministic rollouts of a trained run's policy, with gait metrics."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np

from tars3d_mjx import compat, modes, rundir
from tars3d_mjx import constants as c
from tars3d_mjx.ppo_config import make_network_factory
from tars3d_mjx.rollout import NetworkPolicy, jit_with_policy, rollout


def nominal_env(run: dict, env_overrides: dict | None = None):
  """The run's env on the nominal robot, with `env_overrides` on top: what a run is scored in."""
  return rundir.env_from_run(run, {"randomize.enabled": False, **(env_overrides or {})})


def load_policy(run_dir, step: int | None = None, env_overrides: dict | None = None):
  """(env, deterministic policy fn obs -> action, step) from a run directory alone; the env is the
  run's on the nominal robot (a run trained with domain randomization is scored without it:
  `tars3d robustness` measures the mismatches), with `env_overrides` on top."""
  compat.import_mjx()
  from brax.training.acme import running_statistics
  from brax.training.agents.ppo import networks as ppo_networks
  import ml_collections

  run = rundir.read_run_config(run_dir)
  env = nominal_env(run, env_overrides)
  ppo_cfg = ml_collections.ConfigDict(rundir.tuples(run["ppo_config"]))
  step, tree = rundir.load_checkpoint_tree(run_dir, step)
  normalize = running_statistics.normalize if ppo_cfg.normalize_observations else (lambda x, y: x)
  network = make_network_factory(ppo_cfg)(
    env.policy_observation_size, env.action_size, preprocess_observations_fn=normalize
  )
  make_policy = ppo_networks.make_inference_fn(network)
  normalizer, policy_params, value_params = rundir.inference_params(tree)

  def apply(params, obs):
    return make_policy(params, deterministic=True)(env.policy_obs(obs), jax.random.PRNGKey(0))[0]

  return env, NetworkPolicy(apply, (rundir.policy_normalizer(normalizer), policy_params, value_params)), step


def exported_policy(path, env) -> NetworkPolicy:
  """An exported `.npz` policy (`tars3d export`) as a jax policy for MJX rollouts in `env` (the
  env of its task): the numpy runtime's network (`runtime.policy.forward`) in jnp, its weights
  the params."""
  from tars3d_mjx.runtime.policy import Policy, forward

  loaded = Policy.load(path)  # validates the file
  if loaded.spec.obs_history_steps != env.observation_history_steps:
    raise ValueError(
      f"{path}: its policy sees {loaded.spec.obs_history_steps} earlier observation(s), the env "
      f"{env.observation_history_steps} (--set obs.history_steps={loaded.spec.obs_history_steps})"
    )
  params = (loaded.obs_mean, loaded.obs_std, tuple(zip(loaded.kernels, loaded.biases)))

  def apply(params, obs):
    return forward(jnp, env.policy_obs(obs), *params, loaded.action_size)

  return NetworkPolicy(apply, params)


def axle_turns(pitch, alive):
  """Net turns about the axle per episode from the IMU leg's pitch [steps + 1, episodes] (rad,
  wrapped to (-pi, pi]) and a mask [steps, episodes] of the steps that count (the episode still
  alive before the step): the unwrapped change of pitch over those steps / 2 pi."""
  pitch, alive = np.asarray(pitch), np.asarray(alive)
  step = np.mod(np.diff(pitch, axis=0) + np.pi, 2 * np.pi) - np.pi  # each step's change, < pi
  return (step * alive).sum(0) / (2 * np.pi)


def rollout_arrays(env, policy, episodes: int, steps: int, rng, memory=None):
  """The traceable part of `rollout_metrics`: (start centre [E, 3], start pitch [E], centre
  [T, E, 3], done [T, E], mechanical power [T, E], pitch [T, E]) of `episodes` episodes."""
  site = env.axle_site_id

  def record(s):
    return (
      s.pipeline_state.site_xpos[:, site],
      s.done,
      env.mechanical_power(s.pipeline_state),
      jax.vmap(env.kinematics)(s.pipeline_state).pitch,
    )  # the IMU leg's turn about the axle

  state = jax.vmap(env.reset)(jax.random.split(rng, episodes))
  mem0 = (
    None
    if memory is None
    else jax.tree_util.tree_map(lambda m: jnp.broadcast_to(m, (episodes,) + jnp.shape(m)), memory)
  )
  _, out = rollout(env, policy, state, steps, record, mem0)
  return (state.pipeline_state.site_xpos[:, site], jax.vmap(env.kinematics)(state.pipeline_state).pitch) + out


def metrics_from_arrays(arrays, target_dir, dt: float, mass_kg: float, seconds: float) -> dict:
  """Speed, falls, drift, CoT and turns from `rollout_arrays` (numpy); an episode ends at its
  first fall."""
  start, pitch0, centre, done, power, pitch = map(np.asarray, arrays)
  steps, episodes = done.shape
  pitch = np.concatenate([pitch0[None], pitch])  # [steps + 1, episodes]
  alive_t = np.cumprod(1.0 - done, axis=0)  # [steps, episodes]: alive after each step
  alive_before = np.concatenate([np.ones((1, episodes)), alive_t[:-1]])
  work = (alive_before * power * dt).sum(0)
  length = alive_t.sum(0)  # control steps survived
  last = np.clip(length.astype(int) - 1, 0, steps - 1)
  end = centre[last, np.arange(episodes)]
  progress = (end[:, :2] - start[:, :2]) @ target_dir
  duration = np.maximum(length * dt, dt)
  speed = progress / duration
  travel = end[:, :2] - start[:, :2]
  drift = np.degrees(np.arctan2(travel[:, 1], travel[:, 0]) - np.arctan2(target_dir[1], target_dir[0]))
  drift = (drift + 180) % 360 - 180
  distance = np.maximum(np.linalg.norm(travel, axis=1), 1e-6)
  cot = work / (mass_kg * c.GRAVITY_M_S2 * distance)
  return {
    "episodes": episodes,
    "seconds": seconds,
    "forward_speed_m_s": float(speed.mean()),
    "forward_speed_std": float(speed.std()),
    "fall_rate": float((length < steps).mean()),
    "success_rate": float((length >= steps).mean()),
    "heading_drift_deg": float(np.abs(drift).mean()),
    "cost_of_transport": float(np.median(cot)),
    "episode_length_s": float((length * dt).mean()),
    # Net turns of the body about the axle per episode: ~0 for a walker, many for a roller
    # (a walker that rolls end over end scores a high speed with many turns).
    "axle_turns": float(np.abs(axle_turns(pitch, alive_before)).mean()),
  }


def rollout_metrics(env, policy, episodes: int, seconds: float, seed: int = 0, memory=None) -> dict:
  """Run `episodes` parallel deterministic episodes; an episode ends at its first fall.

  `policy(obs) -> action`; with `memory` (a controller's initial state for one episode, e.g. which
  leg pair stands) it is `policy(obs, memory) -> (action, memory)`, batched over the episodes.
  """
  steps = int(round(seconds / env.dt))
  run = jit_with_policy(lambda pi, rng: rollout_arrays(env, pi, episodes, steps, rng, memory), policy)
  arrays = run(jax.random.PRNGKey(seed))
  mass = float(env.mj_model.body_mass.sum())
  return metrics_from_arrays(arrays, env.task_spec.target_dir, env.dt, mass, seconds)


# The transform task's evaluation schedule: both transitions twice over 20 s.
TRANSFORM_SCHEDULE = "walk:5,roll:5,walk:5,roll:5"


def transform_arrays(env, policy, episodes: int, steps: int, rng):
  """(commanded mode [T, E], performed mode [T, E], done [T, E], forward speed [T, E]) of a
  commanded env's rollout (traceable)."""
  hips = env.qpos_index[: len(c.HIP_JOINTS)]

  def record(s):
    kin = jax.vmap(env.kinematics)(s.pipeline_state)
    return s.info["mode"], modes.performed(jnp, s.pipeline_state.qpos[:, hips]), s.done, kin.lin_vel_b[:, 0]

  state = jax.vmap(env.reset)(jax.random.split(rng, episodes))
  return rollout(env, policy, state, steps, record)[1]


HELD_S = 1.0  # a transition holds when its mode is performed through this last second of its phase


def transform_metrics_from_arrays(arrays, dt: float, settle_steps: int = 10, held_s: float = HELD_S) -> dict:
  """Falls, transitions and the speed in each commanded mode, from `transform_arrays` (numpy).

  An episode ends at its first fall. Per direction: `success_rate`, the share of transitions done
  (the performed mode equal to the command for `settle_steps` steps in a row) and their
  `median_time_s`; `held_rate`, the share after which the commanded mode is still performed in
  every step of the last `held_s` of its phase, the episode alive to the phase's end. A
  transition can succeed and not hold: reached for a moment, then lost again or a fall."""
  commanded, performed, done, speed = map(np.asarray, arrays)
  steps, episodes = done.shape
  alive = np.cumprod(1.0 - done, axis=0) > 0  # alive after each step
  alive_before = np.concatenate([np.ones((1, episodes), bool), alive[:-1]])
  held_steps = max(1, int(round(held_s / dt)))
  by_direction: dict[str, list] = {}  # direction -> [(time_s or None, held)]
  for e in range(episodes):
    length = int(alive[:, e].sum())
    records = modes.transitions(commanded[:length, e], performed[:length, e], dt, settle_steps)
    for k, t in enumerate(records):
      # A phase runs to the next change; the last to the rollout's end, unless the episode fell in it.
      end = records[k + 1]["step"] if k + 1 < len(records) else steps
      window = performed[max(t["step"], end - held_steps) : end, e]
      held = end <= length and bool((window == commanded[t["step"], e]).all())
      by_direction.setdefault(t["direction"], []).append((t["time_s"], held))
  out = {
    "episodes": episodes,
    "seconds": steps * dt,
    "fall_rate": float((alive.sum(0) < steps).mean()),
    "transitions": {},
    "speed_by_mode_m_s": {},
    "performed_commanded_share": float((performed == commanded)[alive_before].mean()),
  }
  for direction, rows in sorted(by_direction.items()):
    done_times = [t for t, _ in rows if t is not None]
    out["transitions"][direction] = {
      "count": len(rows),
      "success_rate": len(done_times) / len(rows),
      "median_time_s": float(np.median(done_times)) if done_times else None,
      "held_rate": float(np.mean([held for _, held in rows])),
    }
  for i, name in enumerate(modes.MODES):
    mask = alive_before & (commanded == i)
    if mask.any():
      out["speed_by_mode_m_s"][name] = float(speed[mask].mean())
  return out


def transform_metrics(env, policy, episodes: int, seconds: float, seed: int = 0) -> dict:
  """`transform_metrics_from_arrays` of `episodes` deterministic episodes of `env` (a commanded
  env, e.g. with command.schedule = TRANSFORM_SCHEDULE)."""
  steps = int(round(seconds / env.dt))
  arrays = jit_with_policy(lambda pi, rng: transform_arrays(env, pi, episodes, steps, rng), policy)(
    jax.random.PRNGKey(seed)
  )
  return transform_metrics_from_arrays(arrays, env.dt)


def evaluate(
  run_dir,
  episodes: int = 16,
  seconds: float = 10.0,
  terrain_amplitude_m: float | None = None,
  out_json: str | None = None,
  video: str | None = None,
  seed: int = 0,
  step: int | None = None,
  physics: dict | None = None,
) -> dict:
  """Metrics of one checkpoint (the latest by default); `seed` draws the episodes' reset noise, so
  a checkpoint chosen on one seed can be reported on another. `physics` ({"physics.KEY": value})
  evaluates under other simulation settings than the run trained with: a robustness check."""
  bad = sorted(k for k in (physics or {}) if not k.startswith("physics."))
  if bad:
    raise ValueError(
      f"--physics takes physics.* settings only, got {', '.join(bad)}; "
      f"valid: {', '.join('physics.' + k for k in default_physics_keys())}"
    )
  if video:
    from tars3d_mjx import video as video_lib

    video_lib.check_video_path(video)  # a bad name fails before any compilation
  overrides = dict(physics or {})
  if terrain_amplitude_m is not None:
    overrides.update({"scene": "terrain", "terrain.amplitude_m": float(terrain_amplitude_m)})
  try:
    env, policy, step = load_policy(run_dir, step, overrides)
  except FileNotFoundError as e:
    raise ValueError(str(e)) from None
  metrics = {"run": str(run_dir), "step": step, "seed": seed, **rollout_metrics(env, policy, episodes, seconds, seed)}
  filmed = (env, policy, seconds)
  if "command" in env.config:
    # A commanded policy: also through the evaluation schedule, both transitions twice.
    # The same policy in the run's env on the schedule: the checkpoint is not read again.
    schedule = {**overrides, "command.schedule": TRANSFORM_SCHEDULE}
    sched_env, sched_policy = nominal_env(rundir.read_run_config(run_dir), schedule), policy
    seconds_sched = sum(s for _, s in modes.parse_schedule(TRANSFORM_SCHEDULE))
    metrics["schedule"] = TRANSFORM_SCHEDULE
    metrics["transform"] = transform_metrics(sched_env, sched_policy, episodes, seconds_sched, seed)
    filmed = (sched_env, sched_policy, seconds_sched)  # the video shows the switches
  if terrain_amplitude_m is not None:
    metrics["terrain_amplitude_m"] = terrain_amplitude_m
  if physics:
    metrics["physics"] = dict(physics)
  from tars3d_mjx.io import atomic_write_text

  if out_json:  # the metrics are written first: a failed video loses nothing
    atomic_write_text(out_json, json.dumps(metrics, indent=2))
  if video:
    film_env, film_policy, film_seconds = filmed
    metrics.update(video_lib.record_video(film_env, film_policy, video, film_seconds))
    if out_json:
      atomic_write_text(out_json, json.dumps(metrics, indent=2))
  return metrics


def default_physics_keys() -> list[str]:
  from tars3d_mjx.envs.base import default_config

  return sorted(default_config().physics.keys())


def format_metrics(m: dict) -> str:
  keys = (
    "step",
    "forward_speed_m_s",
    "fall_rate",
    "heading_drift_deg",
    "cost_of_transport",
    "episode_length_s",
    "axle_turns",
  )
  lines = [f"{k:<20} {m[k]:.4g}" if isinstance(m[k], float) else f"{k:<20} {m[k]}" for k in keys if k in m]
  if "transform" in m:
    t = m["transform"]
    lines.append(
      f"schedule {m['schedule']}: falls {t['fall_rate']:.3g}, in the commanded mode {t['performed_commanded_share']:.3g}"
    )
    for direction, row in t["transitions"].items():
      median = "-" if row["median_time_s"] is None else f"{row['median_time_s']:.2f} s"
      lines.append(
        f"  {direction:<11} {row['success_rate']:.0%} of {row['count']}, median {median}, "
        f"held to the phase's end {row['held_rate']:.0%}"
      )
    for mode, speed in t["speed_by_mode_m_s"].items():
      lines.append(f"  speed commanded {mode:<5} {speed:+.3f} m/s")
  return "\n".join(lines)
