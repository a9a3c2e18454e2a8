"""Where one MJX physics step of an env spends its time: kinematics, collision, the rest of
`mjx.forward` (inertia, actuation, constraint assembly and the solver) and the integrator.

Each phase is timed as a cumulative prefix of the step under jit(vmap) over `--num-envs` envs, on
states taken from the env after `--settle` control steps of random actions (feet on the ground):
  kinematics            mjx.kinematics
  + collision           mjx.kinematics, mjx.collision
  forward               mjx.forward
  step                  mjx.step
so that collision = (+ collision) - kinematics, and so on. `--repeat` physics steps per jitted
call (a lax.scan feeding each output into the next call). Every phase of every env is compiled
and warmed up first, then all are timed in the same rounds of one call each, the fastest round
of each counting (another job on a shared machine can only lengthen a call). Envs take the
`tars3d bench` names, variants included (`terrain:physics.terrain_foot_spheres=3`).

  python3 benchmarks/physics_profile.py --envs roll terrain --num-envs 2048 --json profile.json
"""

from __future__ import annotations

import argparse
import sys

import jax
import jax.numpy as jnp

from tars3d_mjx import bench, compat, heightfield
from tars3d_mjx.rollout import rollout

PHASES = ("kinematics", "+ collision", "forward", "step")


def _phase_fns(mjx):
  def kin(m, d):
    return mjx.kinematics(m, d)

  def kin_col(m, d):
    return mjx.collision(m, mjx.kinematics(m, d))

  return {"kinematics": kin, "+ collision": kin_col, "forward": mjx.forward, "step": mjx.step}


def settled_states(env, num_envs: int, settle: int, seed: int = 0):
  """The env's physics states after `settle` control steps of uniform random actions."""
  key = jax.random.PRNGKey(seed)

  def random_policy(obs, k):
    k, sub = jax.random.split(k)
    return jax.random.uniform(sub, (num_envs, env.action_size), minval=-1.0, maxval=1.0), k

  state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, num_envs))
  state = jax.jit(lambda s: rollout(env, random_policy, s, settle, memory=key)[0])(state)
  return state.pipeline_state


def prepare(name: str, num_envs: int, repeat: int = 20, settle: int = 50):
  """(row, {phase: jitted call of `repeat` physics steps}, {phase: its carry}) of one env, every
  phase compiled and warmed up; `finish` fills the row from the timings."""
  if name == "ant":
    raise ValueError("profile a tars3d env (walk, roll, terrain, transform), not 'ant'")
  env, _ = bench.make_env(name)
  mjx = compat.import_mjx()
  model = env.mjx_model
  data = settled_states(env, num_envs, settle)
  row = {
    "env": name,
    "num_envs": num_envs,
    "repeat": repeat,
    "contacts": int(data._impl.contact.dist.shape[-1]),
    "active_contacts": float(jnp.mean(jnp.sum(data._impl.contact.dist < 0, axis=-1))),
    "constraint_rows": int(data._impl.efc_J.shape[-2]),
  }
  runs = {}
  for phase, fn in _phase_fns(mjx).items():

    def chain(d, fn=fn):
      # The output of each call feeds the next, so XLA cannot drop repeats; qpos/qvel stay the
      # settled ones (only `step` would move them, and it is timed over its own outputs).
      def body(d, _):
        out = jax.vmap(fn, in_axes=(None, 0))(model, d)
        return out, ()

      return jax.lax.scan(body, d, (), length=repeat)[0]

    runs[phase] = jax.jit(chain)
  carries = dict.fromkeys(PHASES, data)
  with heightfield.sphere_collider(env.heightfield_collider):  # traced with the env's heightfield collider
    compile_s = bench.compile_and_warm(runs, carries)
  for phase in PHASES:
    row[phase] = {"compile_s": compile_s[phase]}
  return row, runs, carries


def finish(row: dict, per_call: dict) -> dict:
  for phase in PHASES:
    row[phase]["s_per_batch_step"] = per_call[phase] / row["repeat"]
  cumulative = [row[p]["s_per_batch_step"] for p in PHASES]
  parts = dict(
    zip(
      ("kinematics", "collision", "forward rest", "integrate"),
      [cumulative[0]] + [b - a for a, b in zip(cumulative, cumulative[1:])],
    )
  )
  row["parts_s"] = parts
  row["physics_steps_per_s"] = row["num_envs"] / cumulative[-1]
  return row


def format_table(rows) -> str:
  head = (
    f"{'env':<40} {'envs':>6} {'contacts':>8} {'efc':>5} {'kinematics':>11} {'collision':>10} "
    f"{'forward rest':>12} {'integrate':>10} {'phys steps/s':>13}"
  )
  lines = [head, "-" * len(head)]
  for r in rows:
    p, total = r["parts_s"], r["step"]["s_per_batch_step"]
    share = lambda k, p=p, total=total: f"{100 * p[k] / total:.0f}%"
    lines.append(
      f"{r['env']:<40} {r['num_envs']:>6} {r['contacts']:>8} {r['constraint_rows']:>5} {share('kinematics'):>11} "
      f"{share('collision'):>10} {share('forward rest'):>12} {share('integrate'):>10} {r['physics_steps_per_s']:>13,.0f}"
    )
  return "\n".join(lines)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--envs", nargs="+", default=["roll", "terrain"])
  p.add_argument("--num-envs", type=int, nargs="+", default=[2048])
  p.add_argument("--repeat", type=int, default=20, help="physics steps per jitted call")
  p.add_argument(
    "--calls",
    type=int,
    default=7,
    help="timed rounds (one call of each phase of each env per round; the fastest counts)",
  )
  p.add_argument("--settle", type=int, default=50, help="control steps of random actions before timing")
  p.add_argument("--json")
  args = p.parse_args(argv)

  rows = []
  for n in args.num_envs:
    # Every phase of every env is compiled first, then all are timed in the same rounds (the
    # fastest round of each): a slow spell of a shared machine falls on all of them alike.
    prepared = [prepare(name, n, args.repeat, args.settle) for name in args.envs]
    for (row, _, _), per_call in zip(prepared, bench.time_side_by_side(prepared, args.calls)):
      rows.append(finish(row, per_call))
      print(f"{row['env']} x{n}: {row['physics_steps_per_s']:,.0f} physics steps/s", file=sys.stderr, flush=True)
    if args.json:
      bench.write_profile_json(args.json, "benchmarks/physics_profile.py", argv or sys.argv[1:], rows)
  print(format_table(rows))
  return 0


if __name__ == "__main__":
  sys.exit(main())
