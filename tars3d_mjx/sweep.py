"""`tars3d sweep`: training runs over a grid (or random draws) of env settings, a table at the end.

  tars3d sweep --task roll --grid reward.scales.energy=-0.02,-0.05,-0.1 --seeds 2 --out sweeps/energy
  tars3d sweep --task walk --grid reward.scales.heading=0.5,1,2 --grid task.heading_offset_deg=0,30 --out sweeps/w

Every point is a normal run directory (`<out>/points/<name>`, the name its settings plus a short
hash of them, so two points never share one) trained by `training.train`, then evaluated once
(deterministic episodes: speed, falls, CoT, drift) and labelled by the gait it shows
(`gaits.classify`). `<out>/sweep.json` holds the plan; `<out>/results.csv`, `results.md` and
`results.png` (speed against CoT, coloured by gait) the table.

Any env key may vary (task.*, physics.*, reward.*, ...), and any PPO setting as `ppo.KEY`
(`--grid ppo.num_updates_per_batch=4,8`: learning per sample). Run the same command again after an
interruption: finished points are skipped, a point killed mid-training resumes from its last
checkpoint with the settings saved in its run directory (whatever they are), and a point that
finished training but not its evaluation is evaluated. A point's result depends only on its
settings and seed, so an interruption between points changes nothing; within a point, the
resumed part starts from fresh env states (Brax's PPO does not checkpoint them).

`--parallel K` trains K points at once, each a `tars3d train` process (on a GPU they share the
card: 2048 envs leave an H100 under-used); the default, 1, trains in this process.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import os
import pathlib
import subprocess
import sys
import time

import numpy as np

from tars3d_mjx.config import apply_overrides, parse_value

PLAN_FILE = "sweep.json"
RESULT_FILE = "result.json"  # in each point's run directory, written last


def grid(items: list[str]) -> list[dict]:
  """['a=1,2', 'b=x'] -> [{'a': 1, 'b': 'x'}, {'a': 2, 'b': 'x'}]."""
  axes = []
  for item in items:
    key, sep, values = item.partition("=")
    if not sep or not key or not values:
      raise ValueError(f"grid axis {item!r} is not KEY=V1,V2,... (e.g. reward.scales.energy=-0.02,-0.05)")
    axes.append([(key.strip(), parse_value(v)) for v in values.split(",")])
  return [dict(combo) for combo in itertools.product(*axes)]


def random_points(items: list[str], n: int, seed: int = 0) -> list[dict]:
  """`n` points drawn uniformly from ranges ['a=LOW:HIGH', ...] (floats), reproducibly."""
  rng = np.random.default_rng(seed)
  ranges = []
  for item in items:
    key, sep, span = item.partition("=")
    low, colon, high = span.partition(":")
    if not sep or not colon:
      raise ValueError(f"random axis {item!r} is not KEY=LOW:HIGH (e.g. reward.scales.spin=0:1)")
    ranges.append((key.strip(), float(low), float(high)))
  return [{k: round(float(rng.uniform(lo, hi)), 6) for k, lo, hi in ranges} for _ in range(n)]


def point_name(overrides: dict, seed: int) -> str:
  """Readable and collision-free: the last part of each key with its value, the seed, and a hash
  of the whole setting (two keys ending alike, or values that print alike, still differ)."""
  readable = "_".join(f"{k.split('.')[-1]}={v}" for k, v in overrides.items()) or "default"
  readable = "".join(ch if ch.isalnum() or ch in "=._-" else "-" for ch in readable)[:80]
  digest = hashlib.sha1(json.dumps([overrides, seed], sort_keys=True).encode()).hexdigest()[:6]
  return f"{readable}_s{seed}_{digest}"


PPO_PREFIX = "ppo."  # a point's setting with this prefix is a PPO setting, the rest env settings


def split_point(overrides: dict) -> tuple[dict, dict]:
  """(env settings, PPO settings) of a point: `ppo.KEY` is PPO's KEY."""
  env = {k: v for k, v in overrides.items() if not k.startswith(PPO_PREFIX)}
  ppo = {k[len(PPO_PREFIX) :]: v for k, v in overrides.items() if k.startswith(PPO_PREFIX)}
  return env, ppo


def plan(task: str, points: list[dict], seeds: int, ppo: dict, size: str | None) -> dict:
  """The sweep's plan, every point validated before anything trains. A point that varies PPO
  settings (`ppo.KEY`) keeps them as its "ppo", on top of the sweep's `ppo`."""
  import tars3d_mjx
  from tars3d_mjx import ppo_config

  if seeds < 1:
    raise ValueError(f"--seeds {seeds}: at least 1")
  if not points:
    points = [{}]
  if "seed" in ppo or any(f"{PPO_PREFIX}seed" in overrides for overrides in points):
    raise ValueError("the sweep sets each point's seed: use --seeds N instead of --ppo seed=...")
  rows = []
  for overrides in points:
    env, point_ppo = split_point(overrides)
    both = sorted(set(point_ppo) & set(ppo))
    if both:
      raise ValueError(f"PPO setting(s) {', '.join(both)} given both as --ppo and as a sweep axis (ppo.KEY)")
    apply_overrides(tars3d_mjx.default_config(task), env, what=f"{task} env config")
    apply_overrides(ppo_config.ppo_config(task, size or "full"), {**ppo, **point_ppo}, what="PPO config")
    for seed in range(seeds):
      row = {"name": point_name(overrides, seed), "env": env, "seed": seed}
      if point_ppo:  # absent otherwise: plans of env-only sweeps stay as they were written
        row["ppo"] = point_ppo
      rows.append(row)
  return {"task": task, "size": size, "ppo": ppo, "points": rows}


def check_same_plan(out: pathlib.Path, new: dict) -> None:
  path = out / PLAN_FILE
  if not path.is_file():
    return
  old = json.loads(path.read_text())
  if old != json.loads(json.dumps(new)):
    raise ValueError(
      f"{out} holds another sweep ({path}: task {old['task']}, {len(old['points'])} points); "
      "rerun its own command to resume it, or choose another --out"
    )


def _resumable(run_dir: pathlib.Path) -> bool:
  """Whether a point's run directory holds a run to resume (its config and a checkpoint)."""
  from tars3d_mjx import rundir

  return (run_dir / rundir.CONFIG_FILE).is_file() and bool(rundir.checkpoint_steps(run_dir))


def _train_point(task, run_dir, point, size, ppo, progress) -> None:
  from tars3d_mjx import training

  if _resumable(run_dir):
    training.train(task, run_dir, resume=True, progress=progress)  # its saved settings, whatever they are
  else:
    training.train(task, run_dir, point["env"], point_ppo(point, ppo), size=size, progress=progress)


def point_ppo(point: dict, ppo: dict) -> dict:
  """The PPO settings a point trains with: the sweep's, its own axes and its seed."""
  return {**ppo, **point.get("ppo", {}), "seed": point["seed"]}


def _train_command(task, run_dir, point, size, ppo) -> list[str]:
  cmd = [sys.executable, "-m", "tars3d_mjx.cli", "train"]
  if _resumable(run_dir):
    return cmd + ["--resume", str(run_dir)]
  cmd += ["--task", task, "--out", str(run_dir), "--seed", str(point["seed"])]
  if size:
    cmd += ["--size", size]
  if point["env"]:
    cmd += ["--set"] + [f"{k}={cli_value(v)}" for k, v in point["env"].items()]
  settings = {k: v for k, v in point_ppo(point, ppo).items() if k != "seed"}
  if settings:
    cmd += ["--ppo"] + [f"{k}={cli_value(v)}" for k, v in settings.items()]
  return cmd


def cli_value(v) -> str:
  """A setting as `--set KEY=...` takes it back (config.parse_value): tuples comma-joined, () empty."""
  if isinstance(v, (tuple, list)):
    return ",".join(map(str, v)) if v else "()"
  return str(v)


def evaluate_point(run_dir, episodes: int, seconds: float, seed: int = 0) -> dict:
  """The deterministic evaluation of a point's policy with its gait: one rollout recording
  the whole state, speed / falls / drift / CoT from `evaluate`, the label from `gaits`."""
  from tars3d_mjx import evaluate

  env, policy, step = evaluate.load_policy(run_dir)
  return {"step": step, **gait_metrics(env, policy, episodes, seconds, seed)}


def gait_metrics(env, policy, episodes: int, seconds: float, seed: int = 0) -> dict:
  """`episodes` deterministic episodes of `policy` in `env`, each labelled by its gait
  (`gaits.classify`): the label counts and the mean speed, falls, CoT, drift and turns."""
  from collections import Counter

  import jax

  from tars3d_mjx import gaits
  from tars3d_mjx.rollout import jit_with_policy, rollout

  steps = int(round(seconds / env.dt))

  def run(pi, rng):
    state = jax.vmap(env.reset)(jax.random.split(rng, episodes))
    record = lambda s: (s.pipeline_state, s.done, env.mechanical_power(s.pipeline_state))
    start = (state.pipeline_state, state.done, env.mechanical_power(state.pipeline_state))
    return start, rollout(env, pi, state, steps, record)[1]

  start, (data, done, power) = jit_with_policy(run, policy)(jax.random.PRNGKey(seed))
  stack = lambda a, b: np.concatenate([np.asarray(a)[None], np.asarray(b)])
  data = jax.tree_util.tree_map(stack, start[0], data)
  trajectories = gaits.trajectories_from_data(env, data, np.concatenate([np.asarray(start[1])[None], done]) > 0)
  mass = float(env.mj_model.body_mass.sum())
  power = np.concatenate([np.asarray(start[2])[None], power])
  reports = []
  for i, traj in enumerate(trajectories):
    alive = int(np.argmax(traj.fallen)) + 1 if traj.fallen.any() else len(traj.fallen)
    cut = lambda x, n=alive: x[:n]
    traj = gaits.Trajectory(
      dt=traj.dt,
      centre=cut(traj.centre),
      yaw=cut(traj.yaw),
      pitch=cut(traj.pitch),
      hips=cut(traj.hips),
      contacts=cut(traj.contacts),
      fallen=cut(traj.fallen),
      power_w=cut(power[:, i]),
      mass_kg=mass,
      target_dir=traj.target_dir,
    )
    reports.append(gaits.classify(traj))
  labels = Counter(r.label for r in reports)
  cots = [r.cost_of_transport for r in reports if r.cost_of_transport is not None]
  return {
    "episodes": episodes,
    "seconds": seconds,
    "gait": labels.most_common(1)[0][0],
    "gaits": dict(labels),
    "forward_speed_m_s": float(np.mean([r.speed_m_s for r in reports])),
    "fall_rate": float(np.mean([r.label == "fallen" for r in reports])),
    "cost_of_transport": float(np.median(cots)) if cots else None,
    "heading_drift_deg": float(np.mean([abs(r.heading_drift_deg) for r in reports])),
    "axle_turns": float(np.mean([abs(r.axle_turns) for r in reports])),
    # Episodes per alternating support ("outer/inner pairs", ...) and per set of hovering legs.
    "supports": dict(Counter(r.support for r in reports if r.support)),
    "hovering": dict(Counter("+".join(r.hovering) for r in reports if r.hovering)),
  }


def run_sweep(
  task: str,
  out,
  points: list[dict],
  seeds: int = 1,
  ppo: dict | None = None,
  size: str | None = None,
  parallel: int = 1,
  episodes: int = 16,
  seconds: float = 10.0,
  progress: bool = True,
  stop_after: int | None = None,
) -> list[dict]:
  """Train, evaluate and label every point not done yet; write the table; return its rows.
  `stop_after`: train at most this many points in this call (the rest stay for a later one)."""
  from tqdm.auto import tqdm

  from tars3d_mjx.io import atomic_write_text

  if parallel < 1:
    raise ValueError(f"--parallel {parallel}: at least 1")
  out = pathlib.Path(out)
  the_plan = plan(task, points, seeds, dict(ppo or {}), size)
  check_same_plan(out, the_plan)
  out.mkdir(parents=True, exist_ok=True)
  atomic_write_text(out / PLAN_FILE, json.dumps(the_plan, indent=2))
  todo = [p for p in the_plan["points"] if not (out / "points" / p["name"] / RESULT_FILE).is_file()]
  if stop_after is not None:
    todo = todo[:stop_after]
  bar = tqdm(
    total=len(the_plan["points"]),
    initial=len(the_plan["points"]) - len(todo),
    desc="sweep points",
    disable=not progress,
  )
  say = (lambda m: bar.write(f"[tars3d sweep] {m}")) if progress else (lambda m: None)

  def finish(point):
    run_dir = out / "points" / point["name"]
    result = {**point, "run": str(run_dir), **evaluate_point(run_dir, episodes, seconds, seed=1000 + point["seed"])}
    atomic_write_text(run_dir / RESULT_FILE, json.dumps(result, indent=2))
    say(
      f"{point['name']}: {result['forward_speed_m_s']:.3f} m/s, falls {result['fall_rate']:.2f}, gait {result['gait']}"
    )
    bar.update()

  if parallel == 1:
    for point in todo:
      run_dir = out / "points" / point["name"]
      if not _trained(run_dir):
        _train_point(task, run_dir, point, size, the_plan["ppo"], progress=False)
      finish(point)
  else:
    gpus = visible_gpus()
    pending = list(todo)
    free = list(range(parallel))  # process slots; slot k trains on GPU k mod len(gpus)
    running: list[tuple[dict, subprocess.Popen, int]] = []
    while pending or running:
      while pending and free:
        point = pending.pop(0)
        run_dir = out / "points" / point["name"]
        if _trained(run_dir):
          finish(point)
          continue
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        log = open(run_dir.parent / f"{point['name']}.log", "a")
        cmd = _train_command(task, run_dir, point, size, the_plan["ppo"])
        slot = free.pop(0)
        env = dict(os.environ, **slot_env(slot, parallel, gpus))
        running.append((point, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env), slot))
      for point, proc, slot in list(running):
        if proc.poll() is None:
          continue
        running.remove((point, proc, slot))
        free.append(slot)
        if proc.returncode != 0:
          raise RuntimeError(
            f"point {point['name']} failed (exit {proc.returncode}); its log: {out / 'points' / (point['name'] + '.log')}"
          )
        finish(point)
      if running:
        time.sleep(1.0)
  bar.close()
  rows = table(out, the_plan)
  if rows and all(r.get("gait") for r in rows):
    plot(rows, out / "results.png")
  return rows


def visible_gpus() -> list[str]:
  """The NVIDIA GPUs training processes may use: $CUDA_VISIBLE_DEVICES, else `nvidia-smi -L`
  (no GPU, or no driver: [])."""
  ids = os.environ.get("CUDA_VISIBLE_DEVICES")
  if ids is not None:
    return [i.strip() for i in ids.split(",") if i.strip() and i.strip() != "-1"]
  import shutil

  if not shutil.which("nvidia-smi"):
    return []
  try:
    listing = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=30).stdout
  except (OSError, subprocess.SubprocessError):
    return []
  return [str(i) for i, line in enumerate(line for line in listing.splitlines() if line.startswith("GPU "))]


MEMORY_ENV = "TARS3D_SWEEP_MEMORY"  # share of each GPU's memory the sweep's trainings split (0.8)


def slot_env(slot: int, parallel: int, gpus: list[str]) -> dict:
  """Environment of the training process in `slot` of `parallel`: with several GPUs, processes go
  round-robin one per GPU (CUDA_VISIBLE_DEVICES); those sharing one split 80 % of its memory (the
  sweep's own process evaluates finished points beside them, allocating as it goes), or the share
  that $TARS3D_SWEEP_MEMORY gives (two sweeps sharing a card: 0.4 each)."""
  text = os.environ.get(MEMORY_ENV, "0.8")
  try:
    share = float(text)
  except ValueError:
    share = -1.0
  if not 0.0 < share <= 1.0:
    raise ValueError(f"${MEMORY_ENV}={text!r}: a share of the GPU's memory in (0, 1], e.g. 0.4")
  per_device = -(-parallel // len(gpus)) if gpus else parallel
  env = {"XLA_PYTHON_CLIENT_MEM_FRACTION": f"{share / per_device:.3f}"}
  if gpus:
    env["CUDA_VISIBLE_DEVICES"] = gpus[slot % len(gpus)]
  return env


def planned_steps(run_dir: pathlib.Path) -> int:
  """The env steps a point's run is configured to train (its saved PPO config)."""
  import ml_collections

  from tars3d_mjx import ppo_config, rundir

  cfg = ml_collections.ConfigDict(rundir.tuples(rundir.read_run_config(run_dir)["ppo_config"]))
  return ppo_config.total_steps(cfg)


def _trained(run_dir: pathlib.Path) -> bool:
  """Whether a point's training is complete: its last checkpoint is the plan's last epoch."""
  from tars3d_mjx import rundir

  if not _resumable(run_dir):
    return False
  return rundir.checkpoint_steps(run_dir)[-1] >= planned_steps(run_dir)


COLUMNS = (
  "name",
  "seed",
  "gait",
  "forward_speed_m_s",
  "fall_rate",
  "cost_of_transport",
  "heading_drift_deg",
  "axle_turns",
)


def table(out: pathlib.Path, the_plan: dict) -> list[dict]:
  """results.csv and results.md from the points evaluated so far (plan order)."""
  from tars3d_mjx.io import atomic_write_text

  rows = []
  for point in the_plan["points"]:
    path = out / "points" / point["name"] / RESULT_FILE
    if path.is_file():
      rows.append(json.loads(path.read_text()))
  keys = sorted({k for p in the_plan["points"] for k in p["env"]})
  ppo_keys = sorted({k for p in the_plan["points"] for k in p.get("ppo", {})})
  header = list(keys) + [PPO_PREFIX + k for k in ppo_keys] + [c for c in COLUMNS if c != "name"] + ["name"]
  fmt = lambda v: "" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
  buf = io.StringIO()
  writer = csv.writer(buf)
  writer.writerow(header)
  lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
  for r in rows:
    cells = [fmt(r["env"].get(k)) for k in keys] + [fmt(r.get("ppo", {}).get(k)) for k in ppo_keys]
    cells += [fmt(r.get(c)) for c in COLUMNS if c != "name"] + [r["name"]]
    writer.writerow(cells)
    lines.append("| " + " | ".join(cells) + " |")
  atomic_write_text(out / "results.csv", buf.getvalue())
  missing = len(the_plan["points"]) - len(rows)
  note = f"\n{missing} of {len(the_plan['points'])} points not done yet.\n" if missing else ""
  atomic_write_text(out / "results.md", f"Sweep `{out}` ({the_plan['task']}):\n\n" + "\n".join(lines) + "\n" + note)
  return rows


def plot(rows: list[dict], path) -> None:
  """Speed against cost of transport, one colour per gait."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  from tars3d_mjx.io import atomic_save_figure

  fig, ax = plt.subplots(figsize=(6, 4))
  for gait in sorted({r["gait"] for r in rows}):
    mine = [r for r in rows if r["gait"] == gait]
    cot = [r["cost_of_transport"] if r["cost_of_transport"] is not None else np.nan for r in mine]
    ax.scatter(cot, [r["forward_speed_m_s"] for r in mine], label=gait)
  ax.set_xlabel("cost of transport (mechanical)")
  ax.set_ylabel("forward speed (m/s)")
  ax.legend(fontsize=8)
  fig.tight_layout()
  atomic_save_figure(fig, path)
