"""The scripted curved-foot compass walk (`controllers.compass_walk_action`) in the MJX `walk` env.

Parallel 10 s episodes from the env's own reset (all legs vertical, with its reset noise):
`evaluate.rollout_metrics` (speed, falls, cost of transport, turns about the axle), then, from a
trace of the same starts, the share of episodes that got going (made their first swap), and for
those still stepping after `--settle` s (two swaps or more) and not fallen: the steady speed after `--settle` s, the step length and period, set
beside the kinematic prediction of a rocker on soles centred on the axle (the stance pair turns
2 x swap_angle between swaps, so the axle travels (R + extension) x 2 swap_angle a step) and
beside the passive round-foot walker's step time (experiments/round_foot_walk.json). Saves a plot
of every episode's travel. Prints a table; writes JSON and PNG.

Usage: python experiments/scripted_walk.py [--episodes 64] [--settle 4] [--out experiments/scripted_walk]
       [--param swap_angle=0.33 ...] [--video walk.gif]
"""

import argparse
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

import tars3d_mjx
from tars3d_mjx import config, controllers, evaluate
from tars3d_mjx import constants as c
from tars3d_mjx import video as video_lib
from tars3d_mjx.io import atomic_write_text

ROOT = pathlib.Path(__file__).resolve().parent


def parse_params(items) -> controllers.CompassWalkParams:
  """--param KEY=VALUE items over the defaults; a bad key or type fails naming the valid keys."""
  import ml_collections

  defaults = ml_collections.ConfigDict(controllers.CompassWalkParams()._asdict())
  try:
    cfg = config.apply_overrides(defaults, config.parse_assignments(items), what="compass walk")
  except ValueError as e:
    raise SystemExit(f"--param: {e}") from None
  return controllers.CompassWalkParams(**{k: float(v) for k, v in cfg.to_dict().items()})


def trace(env, p, episodes, seconds, seed):
  """Start positions [episodes, 3], axle positions [episodes, steps, 3], done and swap flags and
  the actuators' mechanical power |tau . qdot| (W) [episodes, steps], qpos [episodes, steps, nq]."""
  steps = int(round(seconds / env.dt))

  def one(rng):
    s0 = env.reset(rng)

    def body(carry, _):
      s, mem = carry
      a, new = controllers.compass_walk_action(jnp, s.obs, mem, p)
      s = env.step(s, a)
      power = env.mechanical_power(s.pipeline_state)
      return (s, new), (
        s.pipeline_state.site_xpos[env.axle_site_id],
        s.done,
        new.stance_outer != mem.stance_outer,
        power,
        s.pipeline_state.qpos,
      )

    _, out = jax.lax.scan(body, (s0, controllers.compass_walk_memory(jnp)), None, length=steps)
    return (s0.pipeline_state.site_xpos[env.axle_site_id],) + out

  out = jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(seed), episodes))
  return tuple(map(np.asarray, out))


def main():
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--episodes", type=int, default=64)
  ap.add_argument("--seconds", type=float, default=10.0)
  ap.add_argument("--settle", type=float, default=4.0, help="steady figures from this time on (s)")
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--param", nargs="*", help="CompassWalkParams overrides, e.g. swap_angle=0.3")
  ap.add_argument("--out", default=str(ROOT / "scripted_walk"), help="writes OUT.json and OUT.png")
  ap.add_argument(
    "--video",
    help="also render the first walking episode to this .gif or .mp4 (needs GL: "
    "MUJOCO_GL=egl on a GPU, osmesa on a CPU)",
  )
  args = ap.parse_args()
  if args.video:
    video_lib.check_video_path(args.video)  # a bad name fails before any compilation
  if not 0 <= args.settle < args.seconds:
    raise SystemExit(f"--settle must be in [0, --seconds); got {args.settle}")
  p = parse_params(args.param)
  env = tars3d_mjx.make_env("walk")
  metrics = evaluate.rollout_metrics(
    env,
    jax.vmap(lambda o, m: controllers.compass_walk_action(jnp, o, m, p)),
    args.episodes,
    args.seconds,
    seed=args.seed,
    memory=controllers.compass_walk_memory(jnp),
  )
  start, x, done, swap, power, qpos = trace(env, p, args.episodes, args.seconds, args.seed)
  dt = env.dt
  fell = done.any(1)
  started = swap.any(1)
  k0 = int(round(args.settle / dt))
  walked = (swap[:, k0:].sum(1) >= 2) & ~fell  # still stepping after the settling time
  steady_speed = (x[walked, -1, 0] - x[walked, k0, 0]) / (args.seconds - args.settle)
  swaps_steady = swap[walked, k0:].sum(1)
  step_len = (x[walked, -1, 0] - x[walked, k0, 0]) / np.maximum(swaps_steady, 1)
  step_period = (args.seconds - args.settle) / np.maximum(swaps_steady, 1)
  mass = float(env.mj_model.body_mass.sum())
  cot = power[walked, k0:].sum(1) * dt / (mass * c.GRAVITY_M_S2 * (x[walked, -1, 0] - x[walked, k0, 0]))
  predicted_step = (c.ARC_RADIUS_M + p.extend) * 2.0 * p.swap_angle
  passive = [r for r in json.loads((ROOT / "round_foot_walk.json").read_text()) if "step_time_s" in r]
  passive_t = (min(r["step_time_s"] for r in passive), max(r["step_time_s"] for r in passive))

  def stat(a):
    return {"mean": float(np.mean(a)), "std": float(np.std(a))} if len(a) else None

  out = {
    "params": p._asdict(),
    "episodes": args.episodes,
    "seconds": args.seconds,
    "settle_s": args.settle,
    "rollout_metrics": metrics,
    "started_fraction": float(started.mean()),
    "fell_fraction": float(fell.mean()),
    "stepping_after_settle_fraction": float(walked.mean()),
    "of_those_walking": {
      "steady_speed_m_s": stat(steady_speed),
      "step_length_m": stat(step_len),
      "step_period_s": stat(step_period),
      "cost_of_transport": stat(cot),
    },
    "predicted_step_length_m": predicted_step,
    "passive_round_foot_step_time_s": passive_t,
  }
  w = out["of_those_walking"]
  rows = [
    ("episodes", f"{args.episodes} x {args.seconds:g} s, env reset noise"),
    ("mean forward speed (all)", f"{metrics['forward_speed_m_s']:.3f} m/s"),
    ("falls", f"{fell.sum()} of {args.episodes}"),
    ("got going (first swap)", f"{started.sum()} of {args.episodes}"),
    (f"still stepping after {args.settle:g} s", f"{walked.sum()} of {args.episodes}"),
    ("cost of transport (median, all)", f"{metrics['cost_of_transport']:.2f}"),
    ("turns about the axle", f"{metrics['axle_turns']:.3f}"),
  ]
  if w["steady_speed_m_s"]:
    rows += [
      (
        f"steady speed after {args.settle:g} s",
        f"{w['steady_speed_m_s']['mean']:.3f} +- {w['steady_speed_m_s']['std']:.3f} m/s",
      ),
      ("step length", f"{1000 * w['step_length_m']['mean']:.1f} mm (rocker prediction {1000 * predicted_step:.1f} mm)"),
      (
        "step period",
        f"{w['step_period_s']['mean']:.3f} s (passive round foot {passive_t[0]:.2f}-{passive_t[1]:.2f} s)",
      ),
      ("cost of transport (mech.)", f"{w['cost_of_transport']['mean']:.2f} +- {w['cost_of_transport']['std']:.2f}"),
    ]
  width = max(len(r[0]) for r in rows)
  print("\n".join(f"{k:<{width}}  {v}" for k, v in rows))
  atomic_write_text(args.out + ".json", json.dumps(out, indent=2))
  try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
  except ImportError:
    print("matplotlib is not installed: no plot")
    return
  t = dt * np.arange(1, x.shape[1] + 1)
  fig, ax = plt.subplots(figsize=(7, 4))
  for i in range(args.episodes):
    colour = "tab:red" if fell[i] else ("tab:blue" if started[i] else "tab:grey")
    alive = ~np.cumsum(done[i]).astype(bool)
    ax.plot(t[alive], x[i, alive, 0] - start[i, 0], color=colour, lw=0.8, alpha=0.7)
  ax.plot([], [], color="tab:blue", label="walks")
  ax.plot([], [], color="tab:red", label="falls")
  ax.plot([], [], color="tab:grey", label="never gets going")
  ax.set_xlabel("time (s)")
  ax.set_ylabel("forward travel of the axle (m)")
  ax.set_title("Scripted curved-foot compass walk, MJX walk env")
  ax.legend(loc="upper left")
  ax.grid(alpha=0.3)
  tmp = args.out + ".tmp.png"
  fig.savefig(tmp, dpi=110, bbox_inches="tight")
  pathlib.Path(tmp).replace(args.out + ".png")
  print(f"wrote {args.out}.json and {args.out}.png")
  if args.video and walked.any():
    i = int(np.argmax(walked))
    frames = video_lib.render_frames(env.mj_model, qpos[i], 320, 240, every=5)
    video_lib.write_video(frames, args.video, 1.0 / (env.dt * 5))
    print(f"wrote {args.video}: episode {i}, {len(frames)} frames")


if __name__ == "__main__":
  main()
