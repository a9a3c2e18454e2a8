"""The `tars3d` command line: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import os
import pathlib
import signal
import sys

from tars3d_mjx import constants as c
from tars3d_mjx import modes
from tars3d_mjx.constants import TASKS


def _cmd_bench(args) -> int:
  from tars3d_mjx import bench

  names = args.envs or list(TASKS)
  for n in names:
    if n.partition(":")[0] not in TASKS:
      raise SystemExit(f"unknown env {n!r}; valid env names: {', '.join(TASKS)}")
  on_row = (lambda rows: bench.write_json(rows, args.json)) if args.json else None
  rows = bench.run_bench(
    names,
    args.num_envs,
    args.steps,
    args.calls,
    with_ant=not args.no_ant,
    progress=lambda m: print(m, file=sys.stderr, flush=True),
    on_row=on_row,
  )
  print(bench.format_table(rows))
  return 0


def _cmd_train(args) -> int:
  from tars3d_mjx import ppo_config, timing, training
  from tars3d_mjx.config import parse_assignments

  ppo, env = parse_assignments(args.ppo), parse_assignments(args.set)
  for key, value in (("num_envs", args.num_envs), ("num_timesteps", args.timesteps), ("seed", args.seed)):
    if value is not None:
      if value < (0 if key == "seed" else 1):
        raise SystemExit(
          f"tars3d train: --{key.replace('num_', '').replace('_', '-')} {value} must be at least "
          f"{0 if key == 'seed' else 1}"
        )
      ppo[key] = value
  if args.init_from and args.resume:
    raise SystemExit("--init-from starts a new run; --resume continues one that has its parameters: give one of them")
  if args.resume:
    ignored = [flag for flag, given in (("--task", args.task), ("--out", args.out), ("--size", args.size)) if given]
    if ignored:
      raise SystemExit(
        f"--resume {args.resume}: {', '.join(ignored)} cannot apply (a resumed run keeps the task, "
        "directory and size it was started with); drop them"
      )
    out, resume = args.resume, True
    try:
      ppo_config.check_resume_overrides(ppo)
      training.check_resume_env_overrides(env)
    except ValueError as e:
      raise SystemExit(f"--resume: {e}") from None
  else:
    task = args.task or "roll"
    out, resume = args.out or f"runs/{task}", False
  size = None if args.size in (None, "auto") else args.size
  summary = training.train(
    args.task or "roll",
    out,
    env,
    ppo,
    size=size,
    resume=resume,
    init_from=args.init_from,
    compile_cache=not args.no_compile_cache,
    every_evaluation_beside=args.evaluate_beside,
    reset_beside=not args.reset_first,
    t_launch=timing.process_start_time(),  # the clock counts the imports too
  )
  print(summary_text(summary))
  return 0


def summary_text(summary: dict) -> str:
  """What a finished `tars3d train` says: where things are, how the policy did, what to run next."""
  out = summary["run_dir"]
  lines = [
    f"run {out}: step {summary['step']:,} of {summary['total_steps']:,}"
    + (f" in {summary['wall_s'] / 60:.1f} min" if summary.get("wall_s") else "")
  ]
  last = summary.get("last_eval")
  if last:
    lines.append(
      f"last evaluation: {last['eval/mean_forward_speed_m_s']:.3f} m/s forward, episodes "
      f"{last.get('eval/avg_episode_length', 0):.0f} steps long (Brax's deterministic evaluation)"
    )
  if summary.get("timing"):
    from tars3d_mjx.timing import describe

    lines.append(f"wall time: {describe(summary['timing'])} ({out}/timing.json)")
  lines += [
    f"checkpoints {out}/checkpoints, metrics {out}/metrics.jsonl, TensorBoard: tensorboard --logdir {out}/tb",
    f"next: tars3d eval {out}   (speed, falls, CoT; --video roll.gif films it)",
    f"      tars3d export {out} -o policy.npz && tars3d run --policy policy.npz --backend sim",
  ]
  return "\n".join(lines)


def _compilation_cache() -> None:
  """JAX's persistent compilation cache, as `tars3d train` uses it ($TARS3D_COMPILE_CACHE=off:
  none): an evaluation loads the programs an earlier one compiled for the same env and network."""
  from tars3d_mjx import compat

  compat.enable_compilation_cache(compat.default_cache_dir())


def _cmd_eval(args) -> int:
  from tars3d_mjx import evaluate, video
  from tars3d_mjx.config import parse_assignments

  _compilation_cache()
  try:
    metrics = evaluate.evaluate(
      args.run_dir,
      args.episodes,
      args.seconds,
      args.terrain_amplitude,
      args.json,
      video=args.video,
      seed=args.seed,
      step=args.step,
      physics=parse_assignments(args.physics),
    )
  except (ValueError, video.RenderUnavailable) as e:
    raise SystemExit(f"tars3d eval: {e}") from None
  print(evaluate.format_metrics(metrics))
  return 0


def _check_run_dirs(names, policy_files: bool = False) -> None:
  """Each name a run directory, or with `policy_files` also an exported policy file (.npz)."""
  from tars3d_mjx import rundir

  for name in names:
    if policy_files and str(name).endswith(".npz"):
      if not pathlib.Path(name).is_file():
        raise ValueError(f"{name}: no such policy file")
    elif not (pathlib.Path(name) / rundir.CONFIG_FILE).is_file():
      also = " or a policy file (.npz)" if policy_files else ""
      raise ValueError(f"{name} is not a run directory (no config.json){also}")


def _bar_reference(reference, run_dirs, reports, half) -> float | None:
  """The reference nominal speed of `--reference`: a speed in m/s, or one of the reported runs
  (its nominal speed in the same half)."""
  if reference is None:
    return None
  if reference in run_dirs:
    return reports[run_dirs.index(reference)][half]["nominal"]["forward_speed_m_s"]
  try:
    return float(reference)
  except ValueError:
    raise ValueError(
      f"--reference {reference!r} is neither a speed in m/s nor one of the runs reported: {', '.join(run_dirs)}"
    ) from None


def _cmd_robustness(args) -> int:
  from tars3d_mjx import robustness

  _compilation_cache()
  try:
    if args.reference is not None and not args.bar:
      raise ValueError("--reference is the bar's reference speed: give --bar too")
    if args.bar == "runtime" and args.no_runtime:
      raise ValueError("--bar runtime judges the runtime cases, which --no-runtime skips: give --bar mjx")
    names = robustness.check_cases(args.cases)
    _check_run_dirs(args.run_dirs, policy_files=True)
    reports = {}
    for run_dir in args.run_dirs:
      rep = robustness.report(
        run_dir,
        cases=names,
        episodes=args.episodes,
        starts=args.starts,
        seconds=args.seconds,
        seed=args.seed,
        runtime=not args.no_runtime,
        workers=args.workers,
      )
      rep["command"] = "tars3d " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["robustness"] else "tars3d robustness"
      reports[f"{run_dir} ({rep['trained_with']})"] = rep
      print(robustness.markdown(rep))
    if args.bar:
      reference = _bar_reference(args.reference, args.run_dirs, list(reports.values()), args.bar)
      for rep in reports.values():
        rep["bar"] = robustness.bar(rep, args.bar, reference)
        print(robustness.bar_line(rep, rep["bar"]))
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"tars3d robustness: {e}") from None
  single = next(iter(reports.values())) if len(reports) == 1 else {"reports": reports}
  robustness.write(single, args.json, None)
  if args.markdown:
    from tars3d_mjx.io import atomic_write_text

    atomic_write_text(args.markdown, "\n".join(robustness.markdown(r) for r in reports.values()))
  if args.plot:
    robustness.plot(reports, args.plot)
  return 0


def _cmd_terrain_transfer(args) -> int:
  from tars3d_mjx import terrain_transfer
  from tars3d_mjx.io import write_report

  _compilation_cache()
  try:
    _check_run_dirs(args.run_dirs)
    amplitudes = args.amplitudes or terrain_transfer.AMPLITUDES_M
    table = terrain_transfer.transfer_table(args.run_dirs, amplitudes, args.episodes, args.seconds, args.seed)
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"tars3d terrain-transfer: {e}") from None
  table["command"] = "tars3d " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["terrain-transfer"] else None
  print(terrain_transfer.markdown(table))
  write_report(table, args.json, args.markdown, terrain_transfer.markdown)
  if args.plot:
    terrain_transfer.plot(table, args.plot)
  return 0


def _cmd_sweep(args) -> int:
  from tars3d_mjx import sweep
  from tars3d_mjx.config import parse_assignments

  try:
    points = sweep.grid(args.grid) if args.grid else []
    if args.random:
      if not args.range:
        raise ValueError("--random N needs --range KEY=LOW:HIGH axes to draw from")
      drawn = sweep.random_points(args.range, args.random, args.random_seed)
      points = [{**g, **d} for g in (points or [{}]) for d in drawn]
    ppo = parse_assignments(args.ppo)
    if args.num_envs:
      ppo["num_envs"] = args.num_envs
    if args.timesteps:
      ppo["num_timesteps"] = args.timesteps
    size = None if args.size == "auto" else args.size
    if args.parallel > 1:
      # This process evaluates finished points while the training processes hold their share of
      # the GPU: it allocates as it goes instead of taking jax's default 75 %.
      os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    rows = sweep.run_sweep(
      args.task,
      args.out,
      points,
      seeds=args.seeds,
      ppo=ppo,
      size=size,
      parallel=args.parallel,
      episodes=args.episodes,
      seconds=args.seconds,
    )
  except (ValueError, RuntimeError) as e:
    raise SystemExit(f"tars3d sweep: {e}") from None
  print((pathlib.Path(args.out) / "results.md").read_text())
  print(f"{len(rows)} points; table {args.out}/results.csv, plot {args.out}/results.png")
  return 0


def _cmd_analytic(args) -> int:
  import dataclasses
  import json

  from tars3d_mjx.analytic import rolling, walking

  if args.model == "roll":
    p = rolling.WheelParams(
      mass_kg=args.mass,
      length_m=args.length,
      spokes=args.spokes,
      pre_impact_rate=args.pre_impact_rate,
      hip_torque_nm=args.hip_torque,
    )
    out = rolling.report(p)
    lines = [f"{k:<26} {v:.4g}" if isinstance(v, float) else f"{k:<26} {v}" for k, v in out["derived"].items()]
    lines += ["", "theta'* read two ways (theta'- = measured pre-impact rate):"]
    lines.append(f"  {'reading':<22} {'theta*':>7} {'J* mNms':>8} {'dl mm':>6} {'v m/s':>6} {'CoT':>6} consistent")
    for name in ("measured_rate", "post_impact"):
      r = out["readings"][name]
      lines.append(
        f"  {name:<22} {r['theta_star_rad_s']:>7.3f} {r['steady_impulse_Nms'] * 1e3:>8.2f} "
        f"{r['extension_mm']:>6.2f} {r['speed_m_s']:>6.3f} {r['cot']:>6.3f} {r['self_consistent']}"
      )
    follow = out["readings"]["printed_follow"]
    lines.append(
      "  printed: "
      + "; ".join(f"{q} {f['printed']} nearer {f['nearer']} ({f['relative_error']:.0%} off)" for q, f in follow.items())
    )
    lines += [
      "",
      f"{'printed in the paper':<22} {'printed':>8} {'equation':>10} follows  which assumption would give it",
    ]
    for row in out["comparison"]:
      fe = row["from_equation"]
      fe = f"{fe:.3g}" if isinstance(fe, float) else fe
      lines.append(
        f"{row['quantity']:<22} {row['printed']!s:>8} {fe!s:>10} {'yes' if row['follows'] else 'no':<8} {row['assumption']}"
      )
    from tars3d_mjx.analytic import hybrid_roll

    hp = hybrid_roll.HybridParams(mass_kg=args.mass, length_m=args.length, spokes=args.spokes, lead_gain=args.lead_gain)
    j, x = hybrid_roll.impulse_for_pre_rate(hp, args.pre_impact_rate)
    hp = dataclasses.replace(hp, impulse=j)
    hy = hybrid_roll.report(hp, x0=x)
    hy.update(impulse_Nms=j, lead_gain=args.lead_gain, cost_of_transport=hybrid_roll.cost_of_transport(hp, hy["steps"]))
    out["hybrid_cycle"] = hy
    lines += [
      "",
      f"hybrid cycle (two wheels, hip law phi = {args.lead_gain} theta, theta'- = {args.pre_impact_rate} rad/s):",
      f"  impulse J {j:.4g} N m s, speed {hy['speed_m_s']:.3f} m/s, CoT {hy['cost_of_transport']:.3f}, "
      f"contacts alternate: {hy['alternates']}, each wheel turns {hy['left_turned_deg_per_8']:.1f} deg in 8 contacts",
      f"  inner hip within +-{hy['max_hip_deg']:.1f} deg (limit 150), |Floquet multipliers| max "
      f"{max(hy['floquet_multipliers_abs']):.3f} (stable: {hy['stable']})",
    ]
  else:
    (th, thd), period = walking.fixed_point(args.slope)
    eig = walking.jacobian_eigenvalues(args.slope, (th, thd))
    search = walking.design_search()
    dim = walking.dimensional({"theta": th, "step_time": period}, args.length)
    out = {
      "slope": args.slope,
      "theta": th,
      "theta_dot": thd,
      "step_time_scaled": period,
      "eigenvalue_abs": [float(abs(e)) for e in eig],
      **dim,
      "heel_strike": walking.heel_strike_audit(args.slope, args.length, args.mass, x=(th, thd)),
      "design_search": search,
      "curved_feet_35mm_0.18ms": {
        "point_feet": walking.curved_foot_design(foot_radius_m=0.0),
        "arcs_on_axle": walking.curved_foot_design(),
      },
    }
    lines = [
      f"{k:<28} {v}" for k, v in out.items() if k not in ("design_search", "curved_feet_35mm_0.18ms", "heel_strike")
    ]
    hs = out["heel_strike"]
    lines.append(
      f"heel strike at v- = {hs['v_pre_m_s']:.3f} m/s (mean speed {hs['mean_speed_m_s']:.3f}): paper's "
      f"(1 - cos 2 theta) {hs['paper_formula_v_pre_J'] * 1e3:.3f} mJ, model's exact (sin^2 2 theta) "
      f"{hs['model_exact_J'] * 1e3:.3f} mJ = gravity work {hs['gravity_work_per_step_J'] * 1e3:.3f} mJ per step; "
      f"with the mean speed {hs['paper_formula_mean_speed_J'] * 1e3:.3f} mJ"
    )
    for name, d in out["curved_feet_35mm_0.18ms"].items():
      lines.append(
        f"35 mm at 0.18 m/s, {name}: impact loss {d['energy_change_J'] * 1e3:.3f} mJ/step "
        f"(level ground: {d['extension_m'] * 1e3:.3f} mm extension), passive swing "
        f"{d['passive_swing_s']:.3f} s vs {d['needed_step_s']:.3f} s needed"
      )
    best = search["closest"]
    lines.append(
      f"35 mm at 0.18 m/s exists: {search['exists']}; closest: leg {best['leg_m']} m, slope "
      f"{best['gamma']:.4f}, step {best['step_length_m'] * 1e3:.1f} mm at {best['speed_m_s']:.3f} m/s"
    )
  print("\n".join(lines))
  if args.json:
    from tars3d_mjx.io import atomic_write_text

    atomic_write_text(args.json, json.dumps(out, indent=2, default=float))
  return 0


def _cmd_plot(args) -> int:
  from tars3d_mjx import curves

  try:
    path = curves.plot(args.run_dir, args.output)
  except (FileNotFoundError, ValueError) as e:
    raise SystemExit(f"tars3d plot: {e}") from None
  print(f"training curves of {args.run_dir}: {path}")
  return 0


def _cmd_distill(args) -> int:
  import dataclasses

  from tars3d_mjx import distill
  from tars3d_mjx.config import parse_assignments
  from tars3d_mjx.io import write_report

  given = {f.name: getattr(args, f.name) for f in dataclasses.fields(distill.DistillConfig)}
  cfg = distill.DistillConfig(**{k: v for k, v in given.items() if v is not None})
  record = distill.distill(args.walk, args.roll, args.output, cfg, parse_assignments(args.set) or None)
  if args.json:
    write_report(dict(record, command=" ".join(["tars3d", *sys.argv[1:]])), args.json)
  print(f"wrote {args.output}" + (f" and {args.json}" if args.json else ""))
  return 0


def _cmd_export(args) -> int:
  from tars3d_mjx import export

  path = export.export(args.run_dir, args.output, args.step)
  print(f"wrote {path}")
  return 0


def _stop_on_sigterm(signum, frame):
  # Raised inside the control loop, which commands the safe state before it lets this through.
  raise SystemExit(f"tars3d run: stopped by signal {signal.Signals(signum).name}; safe state commanded")


DEFAULT_MODE_SCHEDULE = "walk:5,roll:5,walk:5,roll:5"  # what a commanded policy follows without --mode-schedule


def _cmd_run(args) -> int:
  import numpy as np

  from tars3d_mjx.runtime import Policy, loop

  signal.signal(signal.SIGTERM, _stop_on_sigterm)
  # Ctrl-C / SIGINT stops the loop in the safe state, also where the process started with SIGINT
  # ignored (a non-interactive shell's background job inherits that, and Python then leaves it so).
  signal.signal(signal.SIGINT, signal.default_int_handler)
  policy = Policy.load(args.policy)
  spec = policy.spec
  schedule = None
  if args.mode_schedule:
    if not spec.takes_command:
      raise SystemExit(f"tars3d run: --mode-schedule: {args.policy} takes no mode command (a transform policy does)")
    try:
      schedule = modes.parse_schedule(args.mode_schedule)
    except ValueError as e:
      raise SystemExit(f"tars3d run: --mode-schedule: {e}") from None
  elif spec.takes_command:
    schedule = modes.parse_schedule(DEFAULT_MODE_SCHEDULE)
    print(f"tars3d run: a commanded policy; mode schedule {DEFAULT_MODE_SCHEDULE}", file=sys.stderr)
  duration = args.duration if args.duration is not None else sum(s for _, s in schedule) if schedule else 10.0
  if args.backend == "sim":
    from tars3d_mjx.runtime.sim import SimBackend

    start = np.where(spec.locked_mask, spec.locked_value, 0.0)
    if schedule and schedule[0][0] == "roll":  # a commanded policy starts in its first mode's pose
      start[: len(c.HIP_JOINTS)] = c.ROLL_HIPS_RAD
    backend = SimBackend(initial_joints=start)
  else:
    from tars3d_mjx.runtime.dynamixel import DynamixelBackend, RobotConfig

    config = RobotConfig.load(args.robot_config) if args.robot_config else RobotConfig()
    backend = DynamixelBackend(args.port, config)
  try:
    summary = loop.run(
      policy.action,
      backend,
      spec,
      duration,
      realtime=args.realtime,
      safe_state=args.safe_state,
      log_path=args.log,
      status=lambda line: print("\r" + line, end="", file=sys.stderr, flush=True),
      escalate_after_s=args.escalate_after,
      mode_schedule=schedule,
    )
  except KeyboardInterrupt:
    raise SystemExit(f"\ntars3d run: interrupted; safe state ({args.safe_state}) commanded") from None
  finally:
    if hasattr(backend, "close"):
      backend.close()
  print(file=sys.stderr)
  for k, v in summary.items():
    print(f"{k:<20} {len(v) if k == 'faults' else v}")
  return 0


def calibration_pose(text: str):
  """--pose: zero (every joint 0), stand or roll (the tasks' starting poses), or 7 numbers."""
  import numpy as np

  from tars3d_mjx.config import parse_value

  if text == "zero":
    return np.zeros(len(c.ACTUATED_JOINTS))
  if text in ("stand", "roll"):
    hips = c.STAND_HIPS_RAD if text == "stand" else c.ROLL_HIPS_RAD
    return np.concatenate([np.asarray(hips, float), np.zeros(len(c.SLIDE_JOINTS))])
  values = parse_value(text)
  if not isinstance(values, tuple) or len(values) != len(c.ACTUATED_JOINTS):
    raise SystemExit(
      f"tars3d robot calibrate: --pose {text!r}; valid: zero, stand, roll or {len(c.ACTUATED_JOINTS)} comma-separated "
      f"joint values ({', '.join(c.ACTUATED_JOINTS)})"
    )
  return np.asarray(values, float)


def _cmd_robot(args) -> int:
  import json

  from tars3d_mjx.runtime import bringup
  from tars3d_mjx.runtime.dynamixel import RobotConfig

  try:
    config = RobotConfig.load(args.robot_config) if args.robot_config else RobotConfig()
    if args.action == "check":
      report = bringup.check(args.port, config)
      print(bringup.format_check(report))
      if args.json:
        from tars3d_mjx.io import atomic_write_text

        atomic_write_text(args.json, json.dumps(report, indent=2))
      return 0 if report["ok"] else 1
    pose = calibration_pose(args.pose)
    calibrated = bringup.calibrate(args.port, config, pose)
    out = args.out or args.robot_config or "robot.json"
    bringup.save_config(calibrated, out)
    print(f"zero offsets (ticks) {list(calibrated.offsets)} for pose {args.pose}; wrote {out}")
    return 0
  except (ValueError, ConnectionError) as e:
    raise SystemExit(f"tars3d robot {args.action}: {e}") from None


def _cmd_assets(args) -> int:
  from tars3d_mjx import model

  for path in model.write_assets():
    print(path)
  return 0


def build_parser() -> argparse.ArgumentParser:
  parser = argparse.ArgumentParser(prog="tars3d", description=__doc__)
  sub = parser.add_subparsers(dest="command", required=True)

  p = sub.add_parser("bench", help="physics steps/s of each env vs Brax MJX ant")
  p.add_argument(
    "--envs",
    nargs="*",
    help="env names (default: all); NAME:KEY=VALUE,... benches a variant, e.g. roll:physics.integrator=euler",
  )
  p.add_argument("--num-envs", type=int, nargs="+", default=[2048, 8192])
  p.add_argument("--steps", type=int, default=100, help="control steps per jitted call")
  p.add_argument("--calls", type=int, default=3, help="timed calls")
  p.add_argument("--no-ant", action="store_true", help="skip the Brax ant baseline")
  p.add_argument("--json", help="write the table as JSON here (rewritten after every row)")
  p.set_defaults(fn=_cmd_bench)

  p = sub.add_parser("train", help="train a policy with Brax PPO (resumable)")
  p.add_argument("--task", choices=TASKS, help="default: roll")
  p.add_argument("--set", nargs="*", metavar="KEY=VALUE", help="env config overrides, e.g. reward.scales.heading=0.5")
  p.add_argument("--ppo", nargs="*", metavar="KEY=VALUE", help="PPO config overrides, e.g. entropy_cost=0.01")
  p.add_argument("--num-envs", type=int)
  p.add_argument("--timesteps", type=int)
  p.add_argument("--seed", type=int)
  p.add_argument(
    "--size",
    choices=("auto", "full", "small", "tiny"),
    help="auto (default): full on a GPU (the paper's network; roll 8192 envs, the other tasks 2048), small on a CPU (256 envs, "
    "rolls in about 20 min on 2 cores); tiny: a smoke test that does not learn",
  )
  p.add_argument("--out", help="run directory (default runs/TASK)")
  p.add_argument(
    "--no-compile-cache",
    action="store_true",
    help="compile everything afresh: no JAX persistent "
    "compilation cache (default: ~/.cache/tars3d/jax, or $TARS3D_COMPILE_CACHE; 'off' disables it too)",
  )
  p.add_argument(
    "--evaluate-beside",
    action="store_true",
    help="run each of Brax's evaluations in a thread beside the next epoch instead of before it "
    "(the starting policy's always runs beside the first); its row and checkpoint follow when the next "
    "evaluation starts",
  )
  p.add_argument(
    "--reset-first",
    action="store_true",
    help="compile and run the first reset of the training envs before the rest of the start-up, as Brax "
    "does (default: in a thread beside it, which the rest waits on only where the first epoch starts; "
    "the same state either way)",
  )
  p.add_argument(
    "--resume",
    metavar="RUN_DIR",
    help="continue this run from its last complete checkpoint "
    "(with --ppo, change settings that keep the state's shapes, e.g. discounting=0.99; "
    "with --set, the reward's, e.g. reward.target_speed_m_s=0.25)",
  )
  p.add_argument(
    "--init-from",
    metavar="RUN_DIR|POLICY.npz",
    help="start a new run from this run's latest policy, value and "
    "normaliser (its network; a fresh optimizer), e.g. the roll policy on --task terrain; or from "
    "an exported policy file (its policy and normaliser, a fresh value function), e.g. "
    "policies/walk.npz on --task transform",
  )
  p.set_defaults(fn=_cmd_train)

  p = sub.add_parser("eval", help="deterministic rollouts of a run's latest checkpoint")
  p.add_argument("run_dir")
  p.add_argument("--episodes", type=int, default=16)
  p.add_argument("--seconds", type=float, default=10.0)
  p.add_argument("--terrain-amplitude", type=float, help="evaluate on rough ground of +- this many metres")
  p.add_argument("--json", help="write the metrics here")
  p.add_argument("--seed", type=int, default=0, help="seed of the episodes' reset noise")
  p.add_argument("--step", type=int, help="evaluate this checkpoint (default: the latest complete one)")
  p.add_argument(
    "--physics",
    nargs="*",
    metavar="physics.KEY=VALUE",
    help="evaluate under other simulation settings, e.g. physics.solver_iterations=1",
  )
  p.add_argument(
    "--video",
    metavar="OUT.mp4|OUT.gif",
    help="also render one deterministic episode (MuJoCo renderer; EGL on a GPU machine)",
  )
  p.set_defaults(fn=_cmd_eval)

  p = sub.add_parser(
    "robustness", help="a run's policy under named robot-model mismatches, in MJX and the runtime sim backend"
  )
  p.add_argument(
    "run_dirs", nargs="+", metavar="RUN", help="one or more runs or exported policies (.npz), reported side by side"
  )
  p.add_argument("--cases", nargs="*", help="cases to run (default: all; nominal always)")
  p.add_argument("--episodes", type=int, default=64, help="MJX episodes per case")
  p.add_argument("--starts", type=int, default=8, help="runtime sim episodes per case")
  p.add_argument("--seconds", type=float, default=10.0)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--no-runtime", action="store_true", help="MJX only")
  p.add_argument(
    "--workers", type=int, default=1, help="processes for the runtime episodes (one core each; same results)"
  )
  p.add_argument("--json", help="write the report(s) here")
  p.add_argument("--markdown", help="write the tables here")
  p.add_argument("--plot", metavar="OUT.png", help="bars per case: speed relative to nominal, and falls")
  p.add_argument(
    "--bar",
    nargs="?",
    const="runtime",
    choices=("runtime", "mjx"),
    help="judge each report against the robustness bar (every case >= 80%% of nominal speed, falls < 5%%; "
    "the runtime cases unless 'mjx'); written into the JSON too",
  )
  p.add_argument(
    "--reference",
    metavar="RUN|M_S",
    help="with --bar: the nominal speed the policy's own must be within 10%% of, as m/s or one of the RUNs "
    "(e.g. the nominal-trained policy reported beside it)",
  )
  p.set_defaults(fn=_cmd_robustness)

  p = sub.add_parser(
    "terrain-transfer", help="runs' policies on rough ground of growing amplitude, beside the paper's Table I"
  )
  p.add_argument("run_dirs", nargs="+", metavar="RUN", help="one or more runs, side by side")
  p.add_argument(
    "--amplitudes",
    type=float,
    nargs="+",
    metavar="M",
    help="terrain amplitudes in metres (default: the paper's table, 0 to +-2 cm)",
  )
  p.add_argument("--episodes", type=int, default=256, help="episodes per run and amplitude")
  p.add_argument("--seconds", type=float, default=10.0)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--json", help="write the table here")
  p.add_argument("--markdown", help="write the markdown table here")
  p.add_argument("--plot", metavar="OUT.png", help="success and speed against amplitude")
  p.set_defaults(fn=_cmd_terrain_transfer)

  p = sub.add_parser(
    "sweep", help="training runs over a grid of env (and ppo.KEY PPO) settings, evaluated and gait-labelled, as a table"
  )
  p.add_argument("--task", choices=TASKS, default="roll")
  p.add_argument(
    "--grid", action="append", default=[], metavar="KEY=V1,V2", help="an axis (repeat for more); ppo.KEY: a PPO setting"
  )
  p.add_argument("--random", type=int, metavar="N", help="also draw N points uniformly from the --range axes")
  p.add_argument("--range", action="append", default=[], metavar="KEY=LOW:HIGH")
  p.add_argument("--random-seed", type=int, default=0)
  p.add_argument("--seeds", type=int, default=1, help="training seeds per point")
  p.add_argument("--ppo", nargs="*", metavar="KEY=VALUE", help="PPO settings of every point")
  p.add_argument("--num-envs", type=int)
  p.add_argument("--timesteps", type=int)
  p.add_argument("--size", choices=("auto", "full", "small", "tiny"), default="auto")
  p.add_argument(
    "--parallel",
    type=int,
    default=1,
    help="points trained at once (processes: one per GPU where there are several, sharing it otherwise)",
  )
  p.add_argument("--episodes", type=int, default=16, help="evaluation episodes per point")
  p.add_argument("--seconds", type=float, default=10.0)
  p.add_argument("--out", required=True, help="the sweep's folder (rerun the command there to resume)")
  p.set_defaults(fn=_cmd_sweep)

  p = sub.add_parser("analytic", help="the paper's closed-form rolling / walking models")
  p.add_argument("model", choices=("roll", "walk"), nargs="?", default="roll")
  p.add_argument("--mass", type=float, default=c.TOTAL_MASS_KG)
  p.add_argument("--length", type=float, default=c.PAPER_LEG_LENGTH_M)
  p.add_argument("--spokes", type=int, default=8)
  p.add_argument("--pre-impact-rate", type=float, default=3.1)
  p.add_argument("--hip-torque", type=float, default=0.0)
  p.add_argument(
    "--lead-gain", type=float, default=0.5, help="hybrid cycle: the airborne wheel leads by this times the stance angle"
  )
  p.add_argument("--slope", type=float, default=0.009)
  p.add_argument("--json")
  p.set_defaults(fn=_cmd_analytic)

  p = sub.add_parser("plot", help="a run's training curves (speed per step, reward terms, learning rate, KL) as a PNG")
  p.add_argument("run_dir")
  p.add_argument("-o", "--output", help="PNG path (default RUN/curves.png)")
  p.set_defaults(fn=_cmd_plot)

  p = sub.add_parser(
    "distill",
    help="one transform policy from the walk and roll policies (DAgger), for `tars3d run` or --init-from",
  )
  p.add_argument("--walk", default="policies/walk.npz", help="the walk expert (default: policies/walk.npz)")
  p.add_argument("--roll", default="policies/roll.npz", help="the roll expert (default: policies/roll.npz)")
  p.add_argument("-o", "--output", default="policies/transform_distilled.npz", help="the student's policy file")
  p.add_argument("--json", help="write the record (per round: samples, loss, the student's schedule metrics) here")
  p.add_argument("--set", nargs="*", metavar="KEY=VALUE", help="transform env overrides, e.g. command.hold_s=2,4")
  p.add_argument("--envs", type=int, help="parallel episodes per round (default 256)")
  p.add_argument("--seconds", type=float, help="episode length of a round (default 10)")
  p.add_argument("--rounds", type=int, help="DAgger rounds; the expert acts with probability 0.5 ** round (default 4)")
  p.add_argument("--updates", type=int, help="gradient steps after each round (default 8000)")
  p.add_argument("--batch", type=int, help="minibatch size (default 1024)")
  p.add_argument("--learning-rate", dest="learning_rate", type=float, help="Adam's (default 1e-3)")
  p.add_argument(
    "--min-std", dest="min_std", type=float, help="floor of the per-joint std PPO starts from (default 0.05)"
  )
  p.add_argument(
    "--eval-episodes", dest="eval_episodes", type=int, help="per round on the eval schedule; 0: none (default 64)"
  )
  p.add_argument("--eval-seconds", dest="eval_seconds", type=float, help="(default 20)")
  p.add_argument("--seed", type=int, help="(default 0)")
  p.set_defaults(fn=_cmd_distill)

  p = sub.add_parser("export", help="a run's checkpoint as a numpy .npz policy for the robot")
  p.add_argument("run_dir")
  p.add_argument("-o", "--output", default="policy.npz")
  p.add_argument("--step", type=int, help="checkpoint step (default: the latest complete one)")
  p.set_defaults(fn=_cmd_export)

  p = sub.add_parser("run", help="run an exported policy in the 100 Hz runtime loop")
  p.add_argument("--policy", required=True, help="policy .npz from `tars3d export`")
  p.add_argument("--backend", choices=("sim", "dynamixel"), default="sim")
  p.add_argument("--port", default="/dev/ttyUSB0")
  p.add_argument("--robot-config", help="JSON: servo ids, tick offsets, directions, baudrate")
  p.add_argument("--duration", type=float, help="seconds (default: 10, or a mode schedule's length)")
  p.add_argument("--realtime", action="store_true", help="pace the loop at 100 Hz (default: as fast as possible)")
  p.add_argument(
    "--safe-state",
    choices=("hold", "torque_off"),
    default="hold",
    help="on a fault: hold the last safe targets, or torque off and stop (default: hold)",
  )
  p.add_argument(
    "--escalate-after",
    type=float,
    default=0.5,
    metavar="S",
    help="a fault that lasts this long turns hold into torque off and stops the run (default 0.5 s)",
  )
  p.add_argument("--log", help="write observations, actions, targets and faults here (JSON lines)")
  p.add_argument(
    "--mode-schedule",
    metavar="MODE:S,...",
    help=f"a transform policy's commands, e.g. walk:5,roll:5,walk:5 (modes: {', '.join(modes.MODES)}; "
    f"default {DEFAULT_MODE_SCHEDULE}); the last mode holds after the schedule ends",
  )
  p.set_defaults(fn=_cmd_run)

  p = sub.add_parser("robot", help="bring-up: check the servos and IMU, or calibrate the zero offsets (torque off)")
  p.add_argument("action", choices=("check", "calibrate"))
  p.add_argument("--port", default="/dev/ttyUSB0")
  p.add_argument(
    "--robot-config", help="robot.json to check or to start the calibration from (example: examples/robot.json)"
  )
  p.add_argument("--json", help="check: write the report here")
  p.add_argument(
    "--pose",
    default="zero",
    help="calibrate: the pose the robot is held in: zero (every joint 0), stand, roll, or 7 comma-separated values",
  )
  p.add_argument("-o", "--out", help="calibrate: where to write the config (default: --robot-config, else robot.json)")
  p.set_defaults(fn=_cmd_robot)

  p = sub.add_parser("assets", help="regenerate assets/*.xml from tars3d_mjx/constants.py")
  p.set_defaults(fn=_cmd_assets)
  return parser


# What a user can get wrong (a bad value, a missing or unreadable file, a run directory in use):
# one line naming it and a non-zero exit, not a traceback.
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, PermissionError)


def main(argv=None) -> int:
  args = build_parser().parse_args(argv)
  try:
    return args.fn(args)
  except USER_ERRORS as e:
    raise SystemExit(f"tars3d {args.command}: {e}") from None


if __name__ == "__main__":
  sys.exit(main())
