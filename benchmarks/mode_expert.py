"""The mode expert of `tars3d distill` on the walk -> roll -> walk -> roll schedule, folding two
ways: with the fold pose (the expert `tars3d distill` uses) and with the roll policy driving the
inner hip and slides while the outer hips fold (`distill.mode_expert(fold=...)`); with
`--student`, also a commanded policy file (e.g. the student `tars3d distill` wrote) on the same
episodes.

Per variant: the schedule metrics of `evaluate.transform_metrics` (falls, transitions, speed per
mode) and when the falls come (10th, 50th and 90th percentile of the fall times, and the share of
falls in each commanded phase of the schedule).

Usage: python benchmarks/mode_expert.py [--walk policies/walk.npz] [--roll policies/roll.npz]
       [--student policies/transform_distilled.npz] [--episodes 64] [--seed 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import datetime
import pathlib
import shlex
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def measure(make_act, episodes: int, seed: int) -> dict:
  """Schedule metrics of the policy `make_act(env)` returns (policy observations -> actions)."""
  import jax
  import numpy as np

  from tars3d_mjx import evaluate as ev
  from tars3d_mjx import modes
  from tars3d_mjx.envs import make_env

  env = make_env("transform", {"command.schedule": ev.TRANSFORM_SCHEDULE})
  act = make_act(env)
  seconds = 20.0
  steps = int(round(seconds / env.dt))
  arrays = jax.jit(lambda rng: ev.transform_arrays(env, lambda obs: act(env.policy_obs(obs)), episodes, steps, rng))(
    jax.random.PRNGKey(seed)
  )
  out = ev.transform_metrics_from_arrays(arrays, env.dt)
  done = np.asarray(arrays[2])
  fell = done.any(0)
  times = np.argmax(done, 0)[fell] * env.dt
  schedule = modes.parse_schedule(ev.TRANSFORM_SCHEDULE)
  ends = np.cumsum([s for _, s in schedule])
  phase = np.searchsorted(ends, times, side="right")
  out["fall_times_s"] = {f"p{q}": float(np.percentile(times, q)) for q in (10, 50, 90)} if fell.any() else {}
  out["falls_by_phase"] = {
    f"{i}: {mode} {ends[i] - s:g}-{ends[i]:g} s": float(np.mean(phase == i)) if fell.any() else 0.0
    for i, (mode, s) in enumerate(schedule)
  }
  return out


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--walk", default="policies/walk.npz")
  parser.add_argument("--roll", default="policies/roll.npz")
  parser.add_argument("--student", help="also this commanded policy file (e.g. policies/transform_distilled.npz)")
  parser.add_argument("--episodes", type=int, default=64)
  parser.add_argument("--seed", type=int, default=1)
  parser.add_argument("--json")
  args = parser.parse_args(argv)
  import jax.numpy as jnp

  from tars3d_mjx import distill
  from tars3d_mjx.runtime.policy import Policy, forward

  walk, roll = Policy.load(args.walk), Policy.load(args.roll)

  def expert(fold):
    def make_act(env):
      act = distill.mode_expert(walk, roll, env, fold=fold)
      return lambda obs: act(obs)[0]

    return make_act

  results = {fold: measure(expert(fold), args.episodes, args.seed) for fold in distill.FOLDS}
  if args.student:  # acting deterministically, as exported
    student = Policy.load(args.student)
    net = (jnp.asarray(student.obs_mean), jnp.asarray(student.obs_std), distill._layers(student))
    act = lambda obs: forward(jnp, obs, *net, student.action_size)
    results["student"] = measure(lambda env: act, args.episodes, args.seed)
  print("| policy | falls | walk->roll | roll->walk | falls by phase | fall times p10 / p50 / p90 |")
  print("| --- | ---: | ---: | ---: | --- | --- |")
  for fold, m in results.items():
    t = m["transitions"]
    cells = [
      f"{t[d]['success_rate']:.0%} in {t[d]['median_time_s']:.2f} s, held {t[d]['held_rate']:.0%}"
      if d in t and t[d]["median_time_s"]
      else "-"
      for d in ("walk->roll", "roll->walk")
    ]
    phases = ", ".join(f"{k} {v:.0%}" for k, v in m["falls_by_phase"].items())
    times = " / ".join(f"{v:.1f}" for v in m["fall_times_s"].values()) or "-"
    print(f"| {fold} | {m['fall_rate']:.0%} | {cells[0]} | {cells[1]} | {phases} | {times} |")
  if args.json:
    from tars3d_mjx.io import write_report

    payload = {
      "walk_policy": args.walk,
      "roll_policy": args.roll,
      "student_policy": args.student,
      "episodes": args.episodes,
      "seed": args.seed,
      "date": datetime.date.today().isoformat(),
      "command": "python benchmarks/mode_expert.py " + shlex.join(argv if argv is not None else sys.argv[1:]),
      "results": results,
    }
    write_report(payload, args.json)


if __name__ == "__main__":
  main()
