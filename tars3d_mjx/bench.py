"""`tars3d bench`: physics throughput of every TARS3D env against Brax's MJX `ant`, in one process.

Each env steps under jit(vmap) with uniform random actions in [-1, 1], `steps_per_call` control
steps per jitted call (a lax.scan), timed only after a compile call and a warm-up call (the
first timed call can still recompile when reset's and step's weak types differ).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import json
import os
import platform
import shlex
import time

import jax
import numpy as np

from tars3d_mjx import compat
from tars3d_mjx.rollout import rollout


def card() -> str:
  """What a figure was measured on: the accelerator's name, or the CPU's cores, architecture and jax."""
  if jax.default_backend() == "cpu":
    return f"{os.cpu_count()}-core CPU ({platform.machine().replace('_', '-')}), jax {jax.__version__}"
  return jax.devices()[0].device_kind


@dataclass
class BenchRow:
  env: str
  num_envs: int
  substeps: int
  compile_s: float
  control_steps_per_s: float
  physics_steps_per_s: float
  ratio_to_ant: float | None = None
  wall_s: float = 0.0  # the row's whole time: env build, reset compile, compile, warm-up, timed calls


def make_env(name: str):
  """(env, physics substeps per control step) of an env spec: "ant" (Brax's MJX ant), a task
  ("roll"), or a task with config overrides ("roll:physics.max_contact_points=4,...")."""
  compat.import_mjx()
  if name == "ant":
    from brax import envs as brax_envs

    env = brax_envs.get_environment("ant", backend="mjx")
    return env, int(round(env.dt / env.sys.opt.timestep))  # Brax's PipelineEnv substeps per env step
  import tars3d_mjx
  from tars3d_mjx.config import parse_override_list

  task, _, overrides = name.partition(":")  # "roll:physics.integrator=euler,..." for variants
  env = tars3d_mjx.make_env(task, overrides=parse_override_list(overrides))
  return env, env.n_substeps


def compile_and_warm(runs: dict, carries: dict) -> dict:
  """Compile seconds per program: one call to compile, one to warm up (carries advance in place)."""
  compile_s = {}
  for name, run in runs.items():
    t0 = time.perf_counter()
    carries[name] = jax.block_until_ready(run(carries[name]))
    compile_s[name] = time.perf_counter() - t0
    carries[name] = jax.block_until_ready(run(carries[name]))  # warm-up
  return compile_s


def time_in_rounds(runs: dict, carries: dict, calls: int) -> dict:
  """Seconds per call of each program: the fastest of `calls` rounds that time one call of every
  program in turn. Another job on a shared machine can only lengthen a call, and a slow spell
  falls on all programs alike."""
  times = {name: [] for name in runs}
  for _ in range(calls):
    for name, run in runs.items():
      t0 = time.perf_counter()
      carries[name] = jax.block_until_ready(run(carries[name]))
      times[name].append(time.perf_counter() - t0)
  return {name: float(np.min(t)) for name, t in times.items()}


def time_side_by_side(prepared: list, calls: int) -> list[dict]:
  """For each (row, {program: run}, {program: carry}) of `prepared`, {program: seconds per call},
  every program of every entry timed in the same rounds (`time_in_rounds`)."""
  runs = {(i, p): run for i, (_, r, _) in enumerate(prepared) for p, run in r.items()}
  carries = {(i, p): carry for i, (_, _, c) in enumerate(prepared) for p, carry in c.items()}
  per_call = time_in_rounds(runs, carries, calls)
  return [{p: per_call[(i, p)] for p in r} for i, (_, r, _) in enumerate(prepared)]


def write_profile_json(path: str, script: str, argv: list[str], rows: list[dict], **extra) -> None:
  """A profile's rows (and `extra` fields) with the card, device, jax, the command and the date,
  written atomically."""
  from tars3d_mjx.io import atomic_write_text

  payload = {
    "card": card(),
    "device": str(jax.devices()[0]),
    "jax": jax.__version__,
    "command": shlex.join(["python3", script] + list(argv)),  # quoted where needed, e.g. an empty ""
    "date": time.strftime("%Y-%m-%d"),
    **extra,
    "rows": rows,
  }
  atomic_write_text(path, json.dumps(payload, indent=1, default=float) + "\n")


def bench_env(name: str, num_envs: int, steps_per_call: int = 100, calls: int = 3, seed: int = 0) -> BenchRow:
  t_start = time.perf_counter()
  env, substeps = make_env(name)

  def random_policy(obs, key):
    key, k = jax.random.split(key)
    return jax.random.uniform(k, (num_envs, env.action_size), minval=-1.0, maxval=1.0), key

  def run_steps(state, key):
    return rollout(env, random_policy, state, steps_per_call, memory=key)[0]

  reset = jax.jit(jax.vmap(env.reset))
  run = jax.jit(run_steps)
  key = jax.random.PRNGKey(seed)
  state = reset(jax.random.split(key, num_envs))
  t0 = time.perf_counter()
  state = jax.block_until_ready(run(state, key))
  compile_s = time.perf_counter() - t0
  state = jax.block_until_ready(run(state, jax.random.fold_in(key, 1)))  # warm-up
  t0 = time.perf_counter()
  for i in range(calls):
    state = run(state, jax.random.fold_in(key, 2 + i))
  jax.block_until_ready(state)
  elapsed = time.perf_counter() - t0
  control = num_envs * steps_per_call * calls / elapsed
  return BenchRow(
    name, num_envs, substeps, compile_s, control, control * substeps, wall_s=time.perf_counter() - t_start
  )


def run_bench(env_names, batch_sizes, steps_per_call=100, calls=3, with_ant=True, progress=print, on_row=None):
  """Rows in order: per batch size, ant first (the ratio's baseline), then each env.

  `on_row(rows)` is called after every row with all rows so far (the CLI rewrites its JSON there,
  so a run cut short by a `timeout` keeps what it measured).
  """
  rows = []
  for n in batch_sizes:
    ant = None
    if with_ant:
      ant = bench_env("ant", n, steps_per_call, calls)
      rows.append(ant)
      progress(f"ant x{n}: {ant.physics_steps_per_s:,.0f} physics steps/s ({ant.wall_s:.0f} s)")
      if on_row:
        on_row(rows)
    for name in env_names:
      row = bench_env(name, n, steps_per_call, calls)
      if ant is not None:
        row.ratio_to_ant = row.physics_steps_per_s / ant.physics_steps_per_s
      rows.append(row)
      ratio = "" if row.ratio_to_ant is None else f", {row.ratio_to_ant:.2f} x ant"
      progress(f"{name} x{n}: {row.physics_steps_per_s:,.0f} physics steps/s{ratio} ({row.wall_s:.0f} s)")
      if on_row:
        on_row(rows)
  return rows


def format_table(rows) -> str:
  head = f"{'env':<8} {'envs':>6} {'sub':>4} {'compile s':>10} {'ctrl steps/s':>14} {'phys steps/s':>14} {'/ant':>6}"
  lines = [head, "-" * len(head)]
  for r in rows:
    ratio = "" if r.ratio_to_ant is None else f"{r.ratio_to_ant:.2f}"
    lines.append(
      f"{r.env:<8} {r.num_envs:>6} {r.substeps:>4} {r.compile_s:>10.1f} "
      f"{r.control_steps_per_s:>14,.0f} {r.physics_steps_per_s:>14,.0f} {ratio:>6}"
    )
  return "\n".join(lines)


def child_json(cmd: list[str], what: str, env: dict | None = None) -> dict:
  """Run a benchmark's measuring process `cmd` and return the JSON object on its last stdout
  line; SystemExit naming `what`, after the tail of its stderr, if it fails."""
  import json
  import subprocess
  import sys

  out = subprocess.run(cmd, env=env, capture_output=True, text=True)
  if out.returncode != 0:
    sys.stderr.write(out.stderr[-4000:])
    raise SystemExit(f"{what}: the measuring process failed (exit {out.returncode})")
  return json.loads(out.stdout.strip().splitlines()[-1])


def settings_table(rows: dict[str, dict], cols) -> str:
  """A markdown table of a benchmark's settings: one row per setting name in `rows`, one column
  per (key, header, format spec) in `cols`."""
  lines = ["| setting | " + " | ".join(c[1] for c in cols) + " |", "| --- |" + " ---: |" * len(cols)]
  lines += [f"| {name} | " + " | ".join(format(r[k], f) for k, _, f in cols) + " |" for name, r in rows.items()]
  return "\n".join(lines)


def write_json(rows, path: str) -> None:
  from tars3d_mjx.io import atomic_write_text

  payload = {
    "device": str(jax.devices()[0]),
    "platform": jax.default_backend(),
    "jax": jax.__version__,
    "rows": [asdict(r) for r in rows],
  }
  atomic_write_text(path, json.dumps(payload, indent=2))
