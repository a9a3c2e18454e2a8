"""CPU compilation with XLA's MLIR fusion emitters (XLA's default) against its older code
generation (the package's default where jaxlib has the flag, `tars3d_mjx._fast_cpu_compile`).

Each setting runs in a fresh process with the compilation cache off, one after the other:
  reset, step     compile time of jit(vmap(reset)) and jit(vmap(step)) of the default roll env
                  (--num-envs envs), and the step's run time (ms per control step)
  small config    a short `tars3d train --size small` (--epochs epochs of the small config's
                  256 envs): start-up (compilation and the first evaluation), the later epochs'
                  and evaluations' seconds and the compile seconds, from the run's timing.json

  python3 benchmarks/cpu_compile.py --json benchmarks/results/cpu_compile.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import sys
import tempfile
import time

SETTINGS = {"fusion emitters (XLA default)": "0", "older code generation": "1"}


def _child(num_envs: int, epochs: int) -> dict:
  import jax
  import jax.numpy as jnp

  import tars3d_mjx
  from tars3d_mjx import training
  from tars3d_mjx.ppo_config import ppo_config

  env = tars3d_mjx.make_env("roll")
  keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
  t0 = time.perf_counter()
  reset = jax.jit(jax.vmap(env.reset)).lower(keys).compile()
  reset_s = time.perf_counter() - t0
  state = reset(keys)
  action = jnp.zeros((num_envs, env.action_size), jnp.float32)
  t0 = time.perf_counter()
  step = jax.jit(jax.vmap(env.step)).lower(state, action).compile()
  step_s = time.perf_counter() - t0
  state = jax.block_until_ready(step(state, action))
  t0 = time.perf_counter()
  for _ in range(100):
    state = step(state, action)
  jax.block_until_ready(state)
  step_ms = (time.perf_counter() - t0) * 10
  with tempfile.TemporaryDirectory() as tmp:
    small = ppo_config("roll", "small")
    steps_per_epoch = 4 * small.batch_size * small.unroll_length * small.num_minibatches  # 4 updates
    training.train(
      "roll",
      pathlib.Path(tmp) / "run",
      ppo_overrides={"num_timesteps": epochs * steps_per_epoch, "num_evals": epochs + 1},
      size="small",
      progress=False,
    )
    timing = json.loads((pathlib.Path(tmp) / "run" / "timing.json").read_text())[-1]
  return {
    "reset_compile_s": reset_s,
    "step_compile_s": step_s,
    "step_ms": step_ms,
    "train_startup_s": timing["startup_s"],
    "train_epoch_s": min(timing["epoch_s"][1:]),
    "train_eval_s": min(timing["eval_s"][1:]),
    "train_compile_s": timing["compile_s"],
    "xla_flags": os.environ.get("XLA_FLAGS", ""),
  }


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(
    description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
  )
  ap.add_argument("--num-envs", type=int, default=256, help="envs of the reset and step programs (default 256)")
  ap.add_argument("--epochs", type=int, default=3, help="epochs of the short small-config run (default 3)")
  ap.add_argument("--json", type=pathlib.Path, help="write the table here")
  ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
  args = ap.parse_args(argv)
  if args.epochs < 2:
    ap.error(f"--epochs {args.epochs}: at least 2 (the first epoch holds the compilation)")
  if args.child:
    print(json.dumps(_child(args.num_envs, args.epochs)))
    return 0
  import jax
  import jaxlib.version

  from tars3d_mjx import bench

  rows = {}
  for name, fast in SETTINGS.items():
    env = dict(os.environ, TARS3D_FAST_CPU_COMPILE=fast, TARS3D_COMPILE_CACHE="off")
    env.pop("XLA_FLAGS", None)
    print(f"{name}: compiling and training ...", file=sys.stderr, flush=True)
    rows[name] = bench.child_json(
      [sys.executable, __file__, "--child", "--num-envs", str(args.num_envs), "--epochs", str(args.epochs)], name, env
    )
  cols = [
    ("reset_compile_s", "reset compile (s)", ".1f"),
    ("step_compile_s", "step compile (s)", ".1f"),
    ("step_ms", "step (ms)", ".2f"),
    ("train_startup_s", "small: start-up (s)", ".0f"),
    ("train_epoch_s", "small: epoch (s)", ".2f"),
    ("train_eval_s", "small: evaluation (s)", ".2f"),
    ("train_compile_s", "small: compile (s)", ".0f"),
  ]
  print(bench.settings_table(rows, cols))
  if args.json:
    record = {
      "card": f"{os.cpu_count()}-core CPU ({platform.machine()}), jax {jax.__version__}",
      "jaxlib": jaxlib.version.__version__,
      "date": datetime.date.today().isoformat(),
      "command": "python3 benchmarks/cpu_compile.py " + " ".join(argv if argv is not None else sys.argv[1:]),
      "num_envs": args.num_envs,
      "epochs": args.epochs,
      "rows": rows,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.json.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1))
    tmp.replace(args.json)
  return 0


if __name__ == "__main__":
  sys.exit(main())
