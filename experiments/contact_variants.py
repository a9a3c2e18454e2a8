"""Raw `mjx.step` throughput of solver / contact variants of the TARS3D model vs Brax's ant.

Used to choose the simulation settings in `tars3d_mjx/constants.py`; prints a table and
writes JSON. Usage: python experiments/contact_variants.py [--num-envs 2048] [--json out.json]
"""

import argparse
import json
import time

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from tars3d_mjx import model as robot_model


def steps_per_s(m: mujoco.MjModel, num_envs: int, steps: int = 200) -> float:
  mx = mjx.put_model(m, impl="jax")
  d = mjx.make_data(m)
  d = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (num_envs,) + x.shape), d)
  step = jax.vmap(mjx.step, in_axes=(None, 0))
  run = jax.jit(lambda d: jax.lax.fori_loop(0, steps, lambda _, d: step(mx, d), d))
  d = jax.block_until_ready(run(d))
  d = jax.block_until_ready(run(d))
  t0 = time.perf_counter()
  d = jax.block_until_ready(run(d))
  return num_envs * steps / (time.perf_counter() - t0)


def variants():
  def edit(**opt):
    def f(m):
      for k, v in opt.items():
        if k == "mcp":
          m.numeric_data[0] = v
        else:
          setattr(m.opt, k, v)
      return m

    return f

  return {
    "current": edit(),
    "euler": edit(integrator=mujoco.mjtIntegrator.mjINT_EULER),
    "contacts4": edit(mcp=4),
    "iter1_ls4": edit(iterations=1, ls_iterations=4),
    "cg": edit(solver=mujoco.mjtSolver.mjSOL_CG),
    "euler_contacts4": edit(integrator=mujoco.mjtIntegrator.mjINT_EULER, mcp=4),
    "no_contact": edit(disableflags=mujoco.mjtDisableBit.mjDSBL_CONTACT),
  }


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--num-envs", type=int, default=2048)
  parser.add_argument("--json")
  args = parser.parse_args()
  from brax import envs as brax_envs

  # Brax's MJX ant as its env runs it: 1 Newton iteration, 4 line-search steps, no Euler damping.
  ant = brax_envs.get_environment("ant", backend="mjx").sys.mj_model
  rows = {"ant": steps_per_s(ant, args.num_envs)}
  for name, edit in variants().items():
    rows[name] = steps_per_s(edit(robot_model.load_model("flat")), args.num_envs)
  print(f"{'variant':<18} {'mjx.step/s':>14} {'/ant':>6}   ({jax.devices()[0]}, {args.num_envs} envs)")
  for name, sps in rows.items():
    print(f"{name:<18} {sps:>14,.0f} {sps / rows['ant']:>6.2f}")
  if args.json:
    with open(args.json, "w") as f:
      json.dump({"device": str(jax.devices()[0]), "num_envs": args.num_envs, "steps_per_s": rows}, f, indent=1)


if __name__ == "__main__":
  main()
