"""What an MJX physics setting does to the robot: a 2 cm drop, and uniform random actions.

For each setting (env config overrides, e.g. "physics.integrator=implicitfast,physics.solver_iterations=2"):
- drop: the `walk` env's own `mjx.step` (and heightfield collider) for 3 s from 2 cm above the standing pose, zero targets;
  the axle height at the end, the deepest penetration, and each joint's RMS velocity over the
  last second (the block on arc feet may roll slowly; the joints should hold still);
- random: N envs x 1,000 control steps of uniform random actions in each task, resetting ended
  episodes; the non-finite physics resets and the episodes ended.
Prints a table; writes JSON. Usage:
  python benchmarks/physics_checks.py [--settings "" "physics.solver_iterations=1" ...] [--tasks walk roll]
         [--num-envs 128] [--json out.json]
"""

import argparse
import json

import jax
import jax.numpy as jnp
from mujoco import mjx
import numpy as np

import tars3d_mjx
from tars3d_mjx import heightfield
from tars3d_mjx.config import parse_override_list
from tars3d_mjx.io import atomic_write_text


def drop(overrides: dict, seconds: float = 3.0) -> dict:
  env = tars3d_mjx.make_env("walk", overrides=overrides or None)
  with heightfield.sphere_collider(env.heightfield_collider):  # the env's own ground contact
    return _drop(env, seconds)


def _drop(env, seconds: float) -> dict:
  m = env.mj_model
  data = mjx.make_data(m).replace(qpos=jnp.asarray(m.qpos0).at[2].add(0.02), ctrl=jnp.zeros(m.nu))

  def body(d, _):
    d = mjx.step(env.mjx_model, d)
    contact = d._impl.contact if hasattr(d, "_impl") else d.contact
    return d, (jnp.min(contact.dist), d.qvel)

  run = jax.jit(lambda d: jax.lax.scan(body, d, None, length=int(seconds / m.opt.timestep)))
  data, (dist, qvel) = run(data)
  joints = np.sqrt((np.asarray(qvel)[-int(1.0 / m.opt.timestep) :, 6:] ** 2).mean(axis=0))
  return {
    "finite": bool(np.all(np.isfinite(np.asarray(data.qpos)))),
    "axle_z_m": float(data.qpos[2]),
    "worst_penetration_m": float(dist.min()),
    "joint_rms_vel_max": float(joints.max()),
  }


def random_actions(task: str, overrides: dict, num_envs: int, steps: int = 1000) -> dict:
  env = tars3d_mjx.make_env(task, overrides=overrides or None)

  def run(key):
    state = jax.vmap(env.reset)(jax.random.split(key, num_envs))

    def body(carry, k):
      s, nonfinite, ended = carry
      a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1, maxval=1)
      s = jax.vmap(env.step)(s, a)
      fresh = jax.vmap(env.reset)(jax.random.split(k, num_envs))
      done = s.done > 0
      s = jax.tree_util.tree_map(lambda x, y: jnp.where(done.reshape(done.shape + (1,) * (x.ndim - 1)), y, x), s, fresh)
      return (s, nonfinite + s.metrics["nonfinite"].sum(), ended + done.sum()), ()

    return jax.lax.scan(body, (state, 0.0, 0), jax.random.split(key, steps))[0][1:]

  nonfinite, ended = jax.jit(run)(jax.random.PRNGKey(0))
  return {"env_steps": num_envs * steps, "nonfinite": int(nonfinite), "episodes_ended": int(ended)}


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument(
    "--settings",
    nargs="*",
    default=[
      "",
      "physics.integrator=implicitfast,physics.solver_iterations=2",
      "physics.integrator=implicitfast,physics.solver_iterations=1",
    ],
    help='comma-separated overrides per setting; "" is the default physics',
  )
  ap.add_argument("--tasks", nargs="*", default=["walk", "roll"])
  ap.add_argument("--num-envs", type=int, default=128)
  ap.add_argument("--json")
  args = ap.parse_args()
  rows = []
  for setting in args.settings:
    overrides = parse_override_list(setting)
    row = {"setting": setting or "default", "drop": drop(overrides)}
    row["random"] = {t: random_actions(t, overrides, args.num_envs) for t in args.tasks}
    rows.append(row)
    d = row["drop"]
    rnd = "  ".join(f"{t}: {r['nonfinite']} non-finite, {r['episodes_ended']} ended" for t, r in row["random"].items())
    print(
      f"{row['setting']:<60} drop: axle {d['axle_z_m'] * 1e3:6.1f} mm, worst {d['worst_penetration_m'] * 1e3:5.1f} mm, "
      f"joints {d['joint_rms_vel_max']:.3f} (RMS, last 1 s)  |  {rnd}",
      flush=True,
    )
  if args.json:
    atomic_write_text(args.json, json.dumps({"num_envs": args.num_envs, "rows": rows}, indent=2))


if __name__ == "__main__":
  main()
