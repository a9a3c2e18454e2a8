"""Cross-entropy search over the scripted compass walk's settings in the MJX `walk` env.

The controller is `controllers.compass_walk_action` (cubic scissor hips, speed-held CoG pump,
a start from the env's all-vertical reset). Each generation samples
`--population` settings around the current mean, runs each from `--seeds` fresh random starts
(the env's reset noise) for `--seconds`, and scores it by robust progress:
    score = mean(dx) - std(dx) / 2 - 0.3 m x (fraction of starts that fell),
dx being the axle's +x travel until the end or the first fall. The mean and spread move to the
`--elite` best. At the end the final mean is validated on `--validate` starts never used in the
search, with `evaluate.rollout_metrics` (speed, falls, cost of transport, axle turns).

Prints one line per generation and the validation table; writes JSON.

Usage: python experiments/walk_search.py [--generations 10] [--population 48] [--seeds 4]
       [--seconds 10] [--validate 32] [--json experiments/walk_search.json] [--init earlier.json]
"""

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import controllers, evaluate
from tars3d_mjx.io import atomic_write_text

CHUNK = 24  # settings per jitted call: one call over hundreds of rollouts stalled XLA's CPU runtime
# Searched fields and their bounds (the others keep their defaults: `speed` is the set point, not
# a setting to win by; `lag_s` is the servo's kv / kp).
BOUNDS = {
  "swap_angle": (0.25, 0.38),
  "together": (0.03, 0.15),
  "lift": (0.004, 0.014),
  "lower_at": (-0.9, -0.2),
  "push": (0.004, 0.016),
  "retract": (0.0, 0.6),
  "start_gain": (0.02, 0.3),
}
NAMES = tuple(BOUNDS)
LOW, HIGH = (np.array([BOUNDS[n][i] for n in NAMES]) for i in (0, 1))


def to_params(x):
  return controllers.CompassWalkParams()._replace(**{n: x[..., i] for i, n in enumerate(NAMES)})


def main():
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--generations", type=int, default=10)
  ap.add_argument("--population", type=int, default=48)
  ap.add_argument("--elite", type=int, default=8)
  ap.add_argument("--seeds", type=int, default=4)
  ap.add_argument("--seconds", type=float, default=10.0)
  ap.add_argument("--validate", type=int, default=32)
  ap.add_argument("--json", default="experiments/walk_search.json")
  ap.add_argument("--init", help="start from the final settings of an earlier search's JSON")
  args = ap.parse_args()
  if args.population % CHUNK or args.elite >= args.population:
    raise SystemExit(
      f"--population must be a multiple of {CHUNK} and larger than --elite (got {args.population}, {args.elite})"
    )
  env = tars3d_mjx.make_env("walk")
  steps = int(round(args.seconds / env.dt))

  def run(rng, x):
    p = to_params(x)
    s0 = env.reset(rng)
    x0 = s0.pipeline_state.site_xpos[env.axle_site_id, 0]

    def body(carry, _):
      s, mem, alive, last_x, swaps = carry
      a, new = controllers.compass_walk_action(jnp, s.obs, mem, p)
      swaps = swaps + alive * (new.stance_outer != mem.stance_outer)
      s = env.step(s, a)
      alive = alive * (1.0 - s.done)
      last_x = jnp.where(alive > 0, s.pipeline_state.site_xpos[env.axle_site_id, 0], last_x)
      return (s, new, alive, last_x, swaps), None

    init = (s0, controllers.compass_walk_memory(jnp), jnp.ones(()), x0, jnp.zeros(()))
    (_, _, alive, last_x, swaps), _ = jax.lax.scan(body, init, None, length=steps)
    return last_x - x0, 1.0 - alive, swaps

  batch = jax.jit(jax.vmap(jax.vmap(run, in_axes=(None, 0)), in_axes=(0, None)))  # [seeds, settings]
  rng = np.random.default_rng(0)
  start = controllers.CompassWalkParams()
  if args.init:
    with open(args.init) as f:
      start = start._replace(**{k: v for k, v in json.load(f)["final_params"].items() if k in NAMES})
  mean = np.array([getattr(start, n) for n in NAMES])
  std = 0.25 * (HIGH - LOW)
  history, key = [], jax.random.PRNGKey(1)
  t0 = time.time()
  print(f"{'gen':>3} {'best score':>10} {'mean score':>10} {'best dx (m)':>30}  mean of the elite")
  for gen in range(args.generations):
    xs = np.clip(mean + std * rng.standard_normal((args.population, len(NAMES))), LOW, HIGH)
    xs[0] = mean  # the current mean is always re-scored on the new starts
    key, sub = jax.random.split(key)
    seeds = jax.random.split(sub, args.seeds)
    dx, fell, _ = (
      np.concatenate(parts, 1)
      for parts in zip(
        *[map(np.asarray, batch(seeds, jnp.asarray(xs[i : i + CHUNK], jnp.float32))) for i in range(0, len(xs), CHUNK)]
      )
    )
    score = dx.mean(0) - 0.5 * dx.std(0) - 0.3 * fell.mean(0)
    order = np.argsort(-score)
    elite = xs[order[: args.elite]]
    mean, std = elite.mean(0), np.maximum(elite.std(0), 0.02 * (HIGH - LOW))
    b = order[0]
    history.append(
      {
        "generation": gen,
        "best_score": float(score[b]),
        "mean_score": float(score.mean()),
        "best_dx_m": dx[:, b].tolist(),
        "best_fell": fell[:, b].tolist(),
        "best": dict(zip(NAMES, map(float, xs[b]))),
        "elite_mean": dict(zip(NAMES, map(float, mean))),
      }
    )
    print(
      f"{gen:>3} {score[b]:>10.3f} {score.mean():>10.3f} {' '.join(f'{d:+.2f}' for d in dx[:, b]):>30}  "
      + " ".join(f"{n}={v:.4g}" for n, v in zip(NAMES, mean))
      + f"  ({time.time() - t0:.0f} s)",
      flush=True,
    )

  final = to_params(mean)
  metrics = evaluate.rollout_metrics(
    env,
    jax.vmap(lambda o, m: controllers.compass_walk_action(jnp, o, m, final)),
    args.validate,
    args.seconds,
    seed=12345,
    memory=controllers.compass_walk_memory(jnp),
  )
  # Pair swaps per second: a compass gait swaps about twice a second; a rule that flips the pairs
  # back and forth shows up here as tens.
  _, _, swaps = map(
    np.asarray, batch(jax.random.split(jax.random.PRNGKey(12345), args.validate), jnp.asarray(mean[None], jnp.float32))
  )
  metrics["swaps_per_s"] = float(swaps.sum() / (metrics["episode_length_s"] * args.validate))
  print(f"\nvalidation: the final mean on {args.validate} new starts, {args.seconds} s each")
  print(evaluate.format_metrics(metrics) + f"\nswaps_per_s          {metrics['swaps_per_s']:.3g}")
  atomic_write_text(
    args.json,
    json.dumps(
      {
        "args": vars(args),
        "bounds": BOUNDS,
        "final_params": final._asdict() | dict(zip(NAMES, map(float, mean))),
        "validation": metrics,
        "history": history,
        "seconds_total": time.time() - t0,
      },
      indent=2,
    ),
  )


if __name__ == "__main__":
  main()
