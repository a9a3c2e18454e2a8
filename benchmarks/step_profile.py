"""Where a control step's time goes beyond the physics: an env's step against its physics alone,
and Brax's training wrappers (episode length and auto-reset) on top, with Brax's MJX `ant` beside.

Per env, three programs over the same settled states and the same uniform random actions, each
a lax.scan of `--repeat` control steps under jit(vmap) that feeds each output into the next:
  physics   the physics substeps of one control step and nothing else: for a TARS3D env its
            `_physics` (the action mapped to joint targets, `n_substeps` mjx.step); for ant
            Brax's `pipeline_step` of the action
  env       the env's `step`: physics, plus kinematics, reward, termination, observation (and
            with `randomize.enabled=true` the latency queue, pushes and sensor noise)
  wrapped   the env as `ppo.train` steps it in `tars3d train` (`tars3d_mjx.envs.wrappers.wrap`:
            Brax's episode length and auto-reset, the auto-reset restoring only the physics
            state's fields of a TARS3D env; Brax's own for ant), with `--model-draws` also its
            domain randomization (a model per env)
so `env - physics` is what the env computes besides the physics and `wrapped - env` what the
training wrappers add. For a flat-scene env one more program, `mjcf physics`, steps the same
physics on the model its MJCF compiles to as written, with the plates' 80 terrain spheres that
`model.load_model` leaves out of the flat scene (they touch only the heightfield).

Every program of every env is compiled and warmed up first, then all are timed in the same
rounds of one call each, the fastest round per program counting: another job on a shared
machine can only lengthen a call, and the ratios to ant compare side-by-side timings. Prints a
table and writes JSON.

  python3 benchmarks/step_profile.py --envs ant roll roll:randomize.enabled=true --num-envs 2048 --json step.json
"""

from __future__ import annotations

import argparse
import sys

import jax
import jax.numpy as jnp

from tars3d_mjx import bench, compat
from tars3d_mjx.rollout import rollout

PROGRAMS = ("physics", "env", "wrapped")


def _physics_fn(env, name: str):
  """One control step's physics of one env: (pipeline state, action) -> pipeline state."""
  if name == "ant":
    return env.pipeline_step
  return lambda data, action: env._physics(data, env.action_to_target(jnp.clip(action, -1.0, 1.0), data.ctrl))


def _mjcf_physics(name: str, states):
  """(the physics of one control step of env `name` built on the flat MJCF as written, `states`
  on that model)."""
  from tars3d_mjx import model as robot_model

  mjx = compat.import_mjx()
  with robot_model.flat_scene_as_written():
    env, _ = bench.make_env(name)
  data = jax.vmap(lambda _: mjx.make_data(env.mjx_model, impl="jax"))(jnp.arange(states.qpos.shape[0]))
  data = data.replace(**{k: getattr(states, k) for k in ("qpos", "qvel", "act", "ctrl", "qacc_warmstart", "time")})
  return _physics_fn(env, name), data


def _wrapped(env, model_draws: bool, num_envs: int, seed: int):
  """The env in the wrappers `ppo.train` puts around it as `tars3d train` trains it
  (`tars3d_mjx.envs.wrappers.wrap`: Brax's `training.wrap`, the auto-reset on the physics state's
  fields for a TARS3D env; Brax's own for ant), with the env's domain randomization (a model
  per env) when `model_draws`."""
  from tars3d_mjx.envs import wrappers

  randomization_fn = None
  if model_draws:
    make = getattr(env, "randomization_fn", None)
    fn = make() if make is not None else None
    if fn is None:
      raise ValueError("--model-draws: the env has no domain randomization (set randomize.enabled=true)")
    keys = jax.random.split(jax.random.PRNGKey(seed + 1), num_envs)
    randomization_fn = lambda sys: fn(sys, keys)
  episode_length = 1000
  return wrappers.wrap(env, episode_length=episode_length, action_repeat=1, randomization_fn=randomization_fn)


def prepare(name: str, num_envs: int, repeat: int = 20, settle: int = 20, model_draws=False):
  """(row, {program: jitted call of `repeat` control steps}, {program: its carry}) of one env,
  each program compiled and warmed up; `finish` fills the row from the timings."""
  env, substeps = bench.make_env(name)
  key = jax.random.PRNGKey(0)
  action_size = env.action_size

  def actions(k, i):
    return jax.random.uniform(jax.random.fold_in(k, i), (num_envs, action_size), minval=-1.0, maxval=1.0)

  def random_policy(obs, k):
    k, sub = jax.random.split(k)
    return jax.random.uniform(sub, (num_envs, action_size), minval=-1.0, maxval=1.0), k

  state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, num_envs))
  state = jax.jit(lambda s: rollout(env, random_policy, s, settle, memory=key)[0])(state)
  wrapped = _wrapped(env, model_draws and name != "ant", num_envs, 0)

  def chain(fn):
    def run(carry):
      def body(c, i):
        return fn(c, actions(key, i)), ()

      return jax.lax.scan(body, carry, jnp.arange(repeat))[0]

    return jax.jit(run)

  row = {"env": name, "num_envs": num_envs, "substeps": substeps, "repeat": repeat, "model_draws": model_draws}
  carries = {
    "physics": state.pipeline_state,
    "env": state,
    "wrapped": jax.jit(wrapped.reset)(jax.random.split(key, num_envs)),
  }
  fns = {"physics": jax.vmap(_physics_fn(env, name)), "env": jax.vmap(env.step), "wrapped": wrapped.step}
  if name != "ant" and env.config.scene == "flat":
    mjcf, carries["mjcf physics"] = _mjcf_physics(name, state.pipeline_state)
    fns["mjcf physics"] = jax.vmap(mjcf)
  runs = {p: chain(f) for p, f in fns.items()}
  row["programs"] = {p: {"compile_s": s} for p, s in bench.compile_and_warm(runs, carries).items()}
  return row, runs, carries


def finish(row: dict, per_call: dict) -> dict:
  """The row with each program's seconds per control step and the shares of the wrapped step."""
  for p, s in per_call.items():
    row["programs"][p]["s_per_control_step"] = s / row["repeat"]
  t = {p: v["s_per_control_step"] for p, v in row["programs"].items()}
  if "mjcf physics" in t:
    row["physics_vs_mjcf"] = t["mjcf physics"] / t["physics"]
  row["env_extra_share"] = (t["env"] - t["physics"]) / t["wrapped"]
  row["wrapper_share"] = (t["wrapped"] - t["env"]) / t["wrapped"]
  row["physics_share"] = t["physics"] / t["wrapped"]
  row["control_steps_per_s"] = {p: row["num_envs"] / t[p] for p in PROGRAMS}
  return row


def format_table(rows) -> str:
  lines = [
    "| env | envs | physics | env | wrapped | physics share | env extras | wrappers | wrapped steps/s | × ant "
    "| MJCF's physics | its time / the physics' |",
    "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
  ]
  ant = {r["num_envs"]: r["control_steps_per_s"]["wrapped"] for r in rows if r["env"] == "ant"}
  for r in rows:
    ms = lambda p, r=r: f"{1e3 * r['programs'][p]['s_per_control_step']:.2f} ms"
    sps = r["control_steps_per_s"]["wrapped"]
    ratio = f"{sps / ant[r['num_envs']]:.2f}" if r["num_envs"] in ant else ""
    name = r["env"] + (" (model draws)" if r["model_draws"] else "")
    mjcf = (ms("mjcf physics"), f"{r['physics_vs_mjcf']:.2f}") if "physics_vs_mjcf" in r else ("", "")
    lines.append(
      f"| {name} | {r['num_envs']} | {ms('physics')} | {ms('env')} | {ms('wrapped')} | "
      f"{100 * r['physics_share']:.0f}% | {100 * r['env_extra_share']:.0f}% | {100 * r['wrapper_share']:.0f}% | "
      f"{sps:,.0f} | {ratio} | {mjcf[0]} | {mjcf[1]} |"
    )
  return "\n".join(lines)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--envs", nargs="+", default=["ant", "roll", "roll:randomize.enabled=true"])
  p.add_argument("--num-envs", type=int, nargs="+", default=[2048])
  p.add_argument("--repeat", type=int, default=20, help="control steps per jitted call")
  p.add_argument(
    "--calls", type=int, default=7, help="timed rounds (one call of each program per round; the fastest counts)"
  )
  p.add_argument("--settle", type=int, default=20, help="control steps of random actions before timing")
  p.add_argument(
    "--model-draws",
    action="store_true",
    help="the wrapped program of each env with randomize.enabled also draws a model per env (Brax's randomization_fn)",
  )
  p.add_argument("--json")
  args = p.parse_args(argv)
  compat.import_mjx()
  compat.install()

  rows = []
  for n in args.num_envs:
    # Every program of every env is compiled first, then all are timed in the same rounds: the
    # ratios to ant compare timings taken side by side.
    prepared = [
      prepare(name, n, args.repeat, args.settle, args.model_draws and "randomize.enabled=true" in name)
      for name in args.envs
    ]
    for (row, _, _), per_call in zip(prepared, bench.time_side_by_side(prepared, args.calls)):
      rows.append(finish(row, per_call))
      print(
        f"{row['env']} x{n}: {row['control_steps_per_s']['wrapped']:,.0f} wrapped control steps/s, "
        f"physics {100 * row['physics_share']:.0f}%",
        file=sys.stderr,
        flush=True,
      )
    if args.json:  # after every batch size: a `timeout` cut keeps what was measured
      bench.write_profile_json(args.json, "benchmarks/step_profile.py", argv or sys.argv[1:], rows, wrappers="tars3d")
  print(format_table(rows))
  return 0


if __name__ == "__main__":
  sys.exit(main())
