"""benchmarks/gpu_campaign.sh: what it packs is kept in archives of at most 15 MiB each that unpack
to what was written."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import tarfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "gpu_campaign.sh"


def _pack(out: pathlib.Path) -> None:
  """Runs the campaign's `pack` function alone on the folder `out`."""
  subprocess.run(
    ["bash", "-c", f'source <(sed -n "/^pack() {{/,/^}}/p" {SCRIPT}); OUT={out}; pack'],
    check=True,
  )


def test_pack_splits_an_archive_over_the_return_limit_into_parts_that_join(tmp_path):
  out = tmp_path / "out"
  (out / "runs" / "a").mkdir(parents=True)
  (out / "catalogue").mkdir()
  big = os.urandom(20 * 1024 * 1024)  # incompressible: the archive stays over 15 MiB
  (out / "catalogue" / "big.bin").write_bytes(big)
  (out / "card.txt").write_text("card\n")
  (out / "runs" / "a" / "metrics.jsonl").write_text("{}\n")
  _pack(out)
  names = sorted(p.name for p in out.iterdir())
  assert names == ["results.tgz.part-aa", "results.tgz.part-ab", "runs.tgz"], names
  assert all(p.stat().st_size <= 15 * 1024 * 1024 for p in out.iterdir())
  joined = tmp_path / "results.tgz"
  joined.write_bytes(b"".join((out / n).read_bytes() for n in names[:2]))
  with tarfile.open(joined) as tar:
    tar.extractall(tmp_path / "back", filter="data")
  assert (tmp_path / "back" / "catalogue" / "big.bin").read_bytes() == big
  assert (tmp_path / "back" / "card.txt").read_text() == "card\n"


def test_pack_leaves_small_archives_whole(tmp_path):
  out = tmp_path / "out"
  out.mkdir()
  (out / "card.txt").write_text("card\n")
  _pack(out)
  assert sorted(p.name for p in out.iterdir()) == ["results.tgz"]


def _train_args(cwd: pathlib.Path, resume: str) -> str:
  """The `tars3d train` arguments the campaign's `train` function passes for run `w`, with a
  `python3` on PATH that only records them."""
  bin_dir = cwd / "bin"
  bin_dir.mkdir(exist_ok=True)
  (bin_dir / "python3").write_text('#!/bin/sh\necho "$@" > "$ARGS_FILE"\n')
  (bin_dir / "python3").chmod(0o755)
  funcs = f'source <(sed -n "/^last_checkpoint() {{/,/^}}/p;/^train() {{/,/^}}/p" {SCRIPT})'
  env = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "ARGS_FILE": str(cwd / "args"), "RESUME": resume}
  subprocess.run(["bash", "-c", f"{funcs}; train w 10 --task walk --seed 0"], cwd=cwd, env=env, check=True)
  return (cwd / "args").read_text().split(" ", 3)[-1].strip()


def test_train_resumes_a_kept_run_only_when_asked_and_only_from_a_finished_checkpoint(tmp_path):
  (tmp_path / "runs" / "w" / "checkpoints" / "000000000000.orbax-checkpoint-tmp-1").mkdir(parents=True)
  assert _train_args(tmp_path, "1") == "--out runs/w --task walk --seed 0"  # no finished checkpoint
  (tmp_path / "runs" / "w" / "checkpoints" / "000010000000").mkdir(parents=True)
  assert _train_args(tmp_path, "0") == "--out runs/w --task walk --seed 0"
  assert not (tmp_path / "runs" / "w").exists()  # a new run replaces the old folder
  (tmp_path / "runs" / "w" / "checkpoints" / "000010000000").mkdir(parents=True)
  assert _train_args(tmp_path, "1") == "--resume runs/w"
  assert (tmp_path / "runs" / "w" / "checkpoints" / "000010000000").is_dir()


def _finetune_calls(cwd: pathlib.Path, extra_env: dict[str, str] | None = None) -> tuple[int, list[str]]:
  """The campaign's `finetune walk` with a `python3` that only records each call's arguments:
  (its exit code, one line per python3 call)."""
  bin_dir = cwd / "bin"
  bin_dir.mkdir(exist_ok=True)
  (bin_dir / "python3").write_text('#!/bin/sh\necho "$@" >> "$ARGS_FILE"\n')
  (bin_dir / "python3").chmod(0o755)
  funcs = "".join(f"/^{f}() {{/,/^}}/p;" for f in ("last_checkpoint", "train", "keep", "finetune"))
  env = {
    **os.environ,
    "PATH": f"{bin_dir}:{os.environ['PATH']}",
    "ARGS_FILE": str(cwd / "args"),
    "OUT": str(cwd / "out"),
  }
  env.update(extra_env or {})
  proc = subprocess.run(
    ["bash", "-c", f'source <(sed -n "{funcs}" {SCRIPT}); ROBUST_S=10; finetune walk'], cwd=cwd, env=env
  )
  args = cwd / "args"
  return proc.returncode, args.read_text().splitlines() if args.exists() else []


def test_finetune_starts_the_randomized_run_from_the_nominal_one_and_refuses_without_it(tmp_path):
  code, calls = _finetune_calls(tmp_path)
  assert code == 1 and calls == []  # no runs/walk_nominal_s0: nothing trains
  (tmp_path / "runs" / "walk_nominal_s0").mkdir(parents=True)
  code, calls = _finetune_calls(tmp_path)
  assert code == 0, calls
  assert calls[0] == (
    "-m tars3d_mjx.cli train --out runs/walk_finetune_s0 --task walk --seed 0 --init-from runs/walk_nominal_s0"
  )
  assert calls[1].startswith("-m tars3d_mjx.cli export runs/walk_finetune_s0 -o ")  # kept and exported
  (tmp_path / "args").unlink()
  code, calls = _finetune_calls(tmp_path, {"FINETUNE_INIT": "policies/walk.npz"})
  assert code == 1 and calls == []  # a named start that does not exist
  (tmp_path / "policies").mkdir()
  (tmp_path / "policies" / "walk.npz").write_bytes(b"")
  code, calls = _finetune_calls(tmp_path, {"FINETUNE_INIT": "policies/walk.npz"})
  assert code == 0 and calls[0].endswith("--init-from policies/walk.npz"), calls


DETACHED = ROOT / "benchmarks" / "gpu_detached.sh"


def test_a_detached_job_outlives_the_process_group_that_started_it(tmp_path):
  """`gpu_detached.sh start` in a shell whose whole process group is then killed (as a timed-out
  command's is): the job runs on, and `wait` returns its exit code and shows its output."""
  import signal
  import time

  starter = subprocess.Popen(
    ["bash", "-c", f"bash {DETACHED} start j bash -c 'sleep 2; echo finished; exit 3'; sleep 60"],
    cwd=tmp_path,
    start_new_session=True,
  )
  time.sleep(1)
  os.killpg(starter.pid, signal.SIGKILL)
  starter.wait()
  still = subprocess.run(["bash", str(DETACHED), "wait", "j", "0"], cwd=tmp_path, capture_output=True, text=True)
  assert still.returncode == 124, still.stderr  # running on after its starter's group was killed
  done = subprocess.run(["bash", str(DETACHED), "wait", "j", "30"], cwd=tmp_path, capture_output=True, text=True)
  assert done.returncode == 3 and "finished" in done.stdout, (done.stdout, done.stderr)
  again = subprocess.run(["bash", str(DETACHED), "start", "j", "true"], cwd=tmp_path, capture_output=True, text=True)
  assert again.returncode == 0
  bad = subprocess.run(["bash", str(DETACHED), "wait", "j", "soon"], cwd=tmp_path, capture_output=True, text=True)
  assert bad.returncode == 2 and "'soon'" in bad.stderr


def _stage_trains(cwd: pathlib.Path, env: dict[str, str], echo: str = "$@", refuse: str = "") -> list[str]:
  """The campaign's stages of `env["STAGES"]` with a `python3` that only records `echo` per call:
  the lines of its `train` calls. `refuse`: a `python3 -c` whose XLA_FLAGS hold it fails, as
  XLA stops at a flag it does not know."""
  bin_dir = cwd / "bin"
  bin_dir.mkdir(exist_ok=True)
  check = f'case "$1|$XLA_FLAGS" in "-c|"*{refuse}*) echo "Unknown flag in XLA_FLAGS: x" >&2; exit 1;; esac\n'
  (bin_dir / "python3").write_text(f'#!/bin/sh\n{check if refuse else ""}echo "{echo}" >> "$ARGS_FILE"\n')
  (bin_dir / "python3").chmod(0o755)
  args = cwd / "args"
  args.unlink(missing_ok=True)
  full = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "ARGS_FILE": str(args), "OUT": str(cwd / "out")}
  full.pop("XLA_FLAGS", None)
  subprocess.run(["bash", str(SCRIPT)], cwd=cwd, env={**full, **env}, check=True, capture_output=True)
  return [line for line in args.read_text().splitlines() if " train " in f" {line} "]


def test_the_roll_stage_passes_roll_args_to_every_run_seed_by_seed_then_warm(tmp_path):
  env = {"STAGES": "roll", "SEEDS": "0 1", "EVALS": "6", "ROLL_ARGS": "--num-envs 2048 --timesteps 50000000"}
  assert _stage_trains(tmp_path, env) == [
    f"-m tars3d_mjx.cli train --out runs/{run} --task roll --seed {seed} --ppo num_evals=6 --num-envs 2048 --timesteps 50000000"
    for run, seed in (("roll_s0", 0), ("roll_s1", 1), ("roll_s0_warm", 0))
  ]
  trains = _stage_trains(tmp_path, {**env, "EVALS": "", "ROLL_ARGS": ""})
  assert trains[0] == "-m tars3d_mjx.cli train --out runs/roll_s0 --task roll --seed 0"  # the default config


def test_the_compile_flags_stage_trains_once_per_flag_set_each_on_its_own_cache(tmp_path):
  env = {"STAGES": "compile_flags", "COMPILE_FLAGS": "base|\nfast|--xla_a=1 --xla_b=0"}
  tail = "--task roll --seed 0 --timesteps 10000000 --ppo num_evals=3"
  # Each set exactly as named: the package adds no GPU flag of its own (TARS3D_FAST_GPU_COMPILE=0).
  echo = "[$XLA_FLAGS] [$TARS3D_COMPILE_CACHE] [$TARS3D_FAST_GPU_COMPILE] $@"
  assert _stage_trains(tmp_path, env, echo=echo) == [
    f"[] [/tmp/cache_flags_base] [0] -m tars3d_mjx.cli train --out runs/flags_base {tail}",
    f"[--xla_a=1 --xla_b=0] [/tmp/cache_flags_fast] [0] -m tars3d_mjx.cli train --out runs/flags_fast {tail}",
  ]
  # The default sets: XLA's own, without Triton's GEMM fusions, and that with the lighter autotuner.
  defaults = _stage_trains(tmp_path, {"STAGES": "compile_flags"}, echo="[$XLA_FLAGS] $@")
  assert [line.split("]")[0] + "]" for line in defaults] == [
    "[]",
    "[--xla_gpu_enable_triton_gemm=false]",
    "[--xla_gpu_enable_triton_gemm=false --xla_gpu_autotune_level=1]",
  ]
  # A set XLA refuses is skipped, not trained, and the stage goes on to the next.
  env = {"STAGES": "compile_flags", "COMPILE_FLAGS": "base|\nold|--xla_gone=1\nfast|--xla_a=1", "PACK": "0"}
  kept = _stage_trains(tmp_path, env, echo="[$XLA_FLAGS] $@", refuse="xla_gone")
  assert [line.split("]")[0] + "]" for line in kept] == ["[]", "[--xla_a=1]"]
  assert "Unknown flag" in (tmp_path / "out" / "flags_old_check.txt").read_text()


def test_the_cruise_stage_trains_once_per_speed_from_its_start_or_from_scratch(tmp_path):
  env = {"STAGES": "cruise_roll", "CRUISE_SPEEDS": "0.55 0.62", "CRUISE_STEPS": "1000"}
  (tmp_path / "runs" / "roll_robust_s0").mkdir(parents=True)
  trains = _stage_trains(tmp_path, env, echo="[$XLA_PYTHON_CLIENT_MEM_FRACTION] $@")
  assert sorted(trains) == [
    f"[0.3] -m tars3d_mjx.cli train --out runs/roll_cruise{tag}_s0 --task roll --seed 0 --init-from runs/roll_robust_s0 "
    f"--timesteps 1000 --set reward.target_speed_m_s={speed} randomize.friction_power=3.0"
    for tag, speed in (("055", "0.55"), ("062", "0.62"))
  ]
  # From scratch, one after another each alone on the card (JAX's own memory share), other overrides.
  scratch = {
    **env,
    "CRUISE_INIT": "",
    "CRUISE_PARALLEL": "0",
    "CRUISE_PREFIX": "roll_t",
    "CRUISE_SPEEDS": "0.6",
    "CRUISE_SET": "reward.scales.traction=-1.0",
  }
  assert _stage_trains(tmp_path, scratch, echo="[$XLA_PYTHON_CLIENT_MEM_FRACTION] $@") == [
    "[] -m tars3d_mjx.cli train --out runs/roll_t06_s0 --task roll --seed 0 --timesteps 1000 "
    "--set reward.target_speed_m_s=0.6 reward.scales.traction=-1.0"
  ]


def test_the_robustness_stage_reports_the_named_runs_each_with_a_share_of_the_card(tmp_path):
  for name in ("roll_cruise055_s0", "roll_nominal_s0"):
    (tmp_path / "runs" / name).mkdir(parents=True)
    (tmp_path / "runs" / name / "config.json").write_text("{}")
  env = {"STAGES": "robustness_roll", "ROBUSTNESS_KINDS": "cruise055 missing", "ROBUSTNESS_WORKERS": "3"}
  _stage_trains(tmp_path, env, echo="[$XLA_PYTHON_CLIENT_MEM_FRACTION] $@")
  calls = (tmp_path / "args").read_text().splitlines()
  reports = [line for line in calls if " robustness " in line]
  assert reports == [
    f"[0.2] -m tars3d_mjx.cli robustness runs/roll_cruise055_s0 --workers 3 --json {tmp_path}/out/robustness_roll_cruise055.json"
  ]
  # Exported policies beside them, each into a report of its own.
  _stage_trains(tmp_path, {**env, "ROBUSTNESS_POLICIES": "policies/roll_robust.npz"}, echo="$@")
  calls = (tmp_path / "args").read_text().splitlines()
  assert sorted(line for line in calls if " robustness " in line) == [
    f"-m tars3d_mjx.cli robustness policies/roll_robust.npz --workers 3 --json {tmp_path}/out/robustness_roll_file_roll_robust.json",
    f"-m tars3d_mjx.cli robustness runs/roll_cruise055_s0 --workers 3 --json {tmp_path}/out/robustness_roll_cruise055.json",
  ]


def test_the_ppo_search_trains_every_variant_with_its_ppo_settings_alone_or_at_once(tmp_path):
  env = {
    "STAGES": "ppo_search",
    "PPO_VARIANTS": "config|\nkl|desired_kl=0.02 entropy_cost=0.001",
    "SEARCH_STEPS": "1000",
  }
  echo = "[$XLA_PYTHON_CLIENT_MEM_FRACTION] [$TARS3D_COMPILE_CACHE] $@"
  tail = "--task roll --seed 10 --timesteps 1000 --ppo num_evals=2"
  kl = "desired_kl=0.02 entropy_cost=0.001"

  def expected(share):
    return [
      f"[{share}] [/tmp/cache_search_config_s10] -m tars3d_mjx.cli train --out runs/search_config_s10 {tail}",
      f"[{share}] [/tmp/cache_search_kl_s10] -m tars3d_mjx.cli train --out runs/search_kl_s10 {tail} {kl}",
    ]

  assert _stage_trains(tmp_path, env, echo=echo) == expected("")  # one after another, JAX's own memory share
  assert sorted(_stage_trains(tmp_path, {**env, "SEARCH_PARALLEL": "1"}, echo=echo)) == expected("0.11")
  seeds = _stage_trains(tmp_path, {**env, "SEARCH_SEEDS": "3 4", "PPO_VARIANTS": "kl|desired_kl=0.02"}, echo=echo)
  assert [line.split()[1] for line in seeds] == ["[/tmp/cache_search_kl_s3]", "[/tmp/cache_search_kl_s4]"]
  assert [line.split(" --seed ")[1].split()[0] for line in seeds] == ["3", "4"]
  # An evaluation after every epoch of about the roll config's 5.08M steps; options after the settings.
  long = _stage_trains(tmp_path, {**env, "SEARCH_STEPS": "40000000", "PPO_VARIANTS": "envs|--num-envs 4096"}, echo=echo)
  assert long == [
    "[] [/tmp/cache_search_envs_s10] -m tars3d_mjx.cli train --out runs/search_envs_s10 --task roll --seed 10 "
    "--timesteps 40000000 --ppo num_evals=9 --num-envs 4096"
  ]


def test_the_compile_flags_table_reads_each_runs_flags_timing_and_steps(tmp_path):
  """benchmarks/compile_flags_summary.py: the results page's table from the stage's run folders."""
  import sys

  sys.path.insert(0, str(ROOT / "benchmarks"))
  import compile_flags_summary

  def run(name, flags, epochs, finished=True):
    d = tmp_path / f"flags_{name}"
    d.mkdir()
    timing = {"startup_s": 30.0, "epoch_s": epochs, "eval_s": [2.1] * len(epochs), "compile_s": 60.0}
    slowest = [{"program": "jit(_fun)", "s": 20.0, "phase": "epoch 0"}] if finished else []
    (d / "timing.json").write_text(
      json.dumps([{**timing, "compiles": 120, "slowest_compiles": slowest, "finished": finished}])
    )
    rows = [{"step": s, "eval/episode_reward": 1.0} for s in (0, 5, 10)[: len(epochs) + 1]] + [{"step": 3}]
    (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (d / "xla_flags.txt").write_text(flags + "\n")
    return d

  base, fast = run("base", "", [33.0, 4.9]), run("llvmpar", "--xla_a=true", [20.0], finished=False)
  out = tmp_path / "table.json"
  compile_flags_summary.main([str(base), str(fast), "--json", str(out), "--card", "H", "--note", "n"])
  data = json.loads(out.read_text())
  assert data["card"] == "H" and data["note"] == "n" and "commit" not in data
  assert data["runs"]["base"] == {
    "xla_flags": "",
    "startup_s": 30.0,
    "epoch_s": [33.0, 4.9],
    "eval_s": [2.1, 2.1],
    "compile_s": 60.0,
    "compiles": 120,
    "slowest_compiles": [{"program": "jit(_fun)", "s": 20.0, "phase": "epoch 0"}],
    "finished": True,
    "steps": [0, 5, 10],
  }
  assert data["runs"]["llvmpar"]["xla_flags"] == "--xla_a=true" and data["runs"]["llvmpar"]["finished"] is False
  with pytest.raises(SystemExit, match="no flags_base run among flags_llvmpar"):
    compile_flags_summary.main([str(fast), "--json", str(out)])
  with pytest.raises(SystemExit, match="is not a compile_flags run"):
    compile_flags_summary.main([str(tmp_path), "--json", str(out)])
  (base / "timing.json").unlink()
  with pytest.raises(SystemExit, match="has no timing.json: it stopped before its start-up ended"):
    compile_flags_summary.main([str(base), "--json", str(out)])


def test_the_compile_log_summary_splits_each_programs_compilation_into_its_timed_parts(tmp_path):
  """benchmarks/compile_log_summary.py on XLA's timer lines (the CPU compiler's, as logged here)."""
  import sys

  sys.path.insert(0, str(ROOT / "benchmarks"))
  import compile_log_summary

  head = "I1224 18:27:56.569143    5893 cpu_compiler.cc:1269] "
  lines = [
    head
    + "Running HLO passes on [jit__fun] for CPU time: 2.7 s (2700000 us) (cumulative: 2.7 s, max: 2.7 s, #called: 1)",
    head + "CpuCompiler - Running LLVM verifier time: 14 us (14 us) (cumulative: 14 us, max: 14 us, #called: 1)",
    head + "Compiling [jit__fun] for CPU using JIT time: 6.28 s (6276440 us) (cumulative: 6.81 s)",
    "an unrelated line",
    head + "Running HLO passes on [jit_generate_eval_unroll] for CPU time: 10 s (10000000 us)",
    head + "Compiling [jit_generate_eval_unroll] for CPU using JIT time: 13.6 s (13579877 us)",
    head + "Running HLO passes on [jit__fun] for CPU time: 500 ms (500000 us)",
    head + "Compiling [jit__fun] for CPU using JIT time: 1.5 min (90000000 us)",
  ]
  programs = compile_log_summary.parse(lines)
  named = [(p["program"], p["index"], round(p["total_s"], 3)) for p in programs]
  assert named == [
    ("jit__fun", 0, 6.28),
    ("(unnamed)", 0, 0.0),
    ("jit_generate_eval_unroll", 0, 13.6),
    ("jit__fun", 1, 90.0),
  ]
  assert programs[0]["parts"] == {"Running HLO passes on [] for CPU": 2.7, "Compiling [] for CPU using JIT": 6.28}
  assert programs[3]["parts"]["Running HLO passes on [] for CPU"] == 0.5
  log = tmp_path / "log.txt"
  log.write_text("\n".join(lines))
  out = tmp_path / "programs.json"
  compile_log_summary.main([str(log), "--json", str(out)])
  assert [p["total_s"] for p in json.loads(out.read_text())["programs"]][:2] == [90.0, 13.6]
  # The GPU compiler's timers name the module after " for "; fusion modules are the autotuner's.
  gpu = "I1224 21:03:27.204182   10784 gpu_compiler.cc:2650] "
  programs = compile_log_summary.parse(
    [
      gpu + "GpuCompiler::RunHloPasses for jit__fun time: 9.64 s (9640000 us) (cumulative: 9.7 s)",
      gpu + "GpuCompiler::RunBackend - IR emission for gemm_fusion_dot.92 time: 266 ms (265665 us)",
      gpu + "GpuCompiler::RunBackend - IR emission for gemm_fusion_dot.93 time: 1.5 s (1500000 us)",
      gpu + "NVPTXCompiler::CompileTargetBinary - PtxToCubin for jit__fun time: 18.7 ms (18700 us)",
      gpu + "NVPTXCompiler::CompileTargetBinary - PtxToCubin for jit__fun time: 1.3 ms (1300 us)",
      gpu + "GpuCompiler::RunBackend for jit__fun time: 3.32 s (3320000 us)",
      gpu + "GpuCompiler::RunHloPasses for jit__fun time: 24.5 s (24500000 us)",
      gpu + "GpuCompiler::RunBackend - IR emission for gemm_fusion_dot_general.103 time: 6 s (6000000 us)",
      gpu + "GpuCompiler::RunBackend for jit__fun time: 10.9 s (10900000 us)",
    ]
  )
  named = [(p["program"], p["index"], round(p["total_s"], 3)) for p in programs]
  assert named == [("jit__fun", 0, 12.96), ("(autotuned fusions)", 0, 7.766), ("jit__fun", 1, 35.4)]
  assert programs[0]["parts"]["NVPTXCompiler::CompileTargetBinary - PtxToCubin for []"] == pytest.approx(0.02)
  assert programs[1]["parts"] == pytest.approx(
    {
      "GpuCompiler::RunBackend - IR emission for gemm_fusion_dot": 1.766,
      "GpuCompiler::RunBackend - IR emission for gemm_fusion_dot_general": 6.0,
    }
  )
  log.write_text("no timers here\n")
  with pytest.raises(SystemExit, match="no XLA timer lines in"):
    compile_log_summary.main([str(log)])
  with pytest.raises(SystemExit, match="no log at"):
    compile_log_summary.main([str(tmp_path / "missing.txt")])


def test_cruise_hold_evaluates_finished_runs_as_they_are_and_refuses_no_cruise_speed(tmp_path, monkeypatch):
  """benchmarks/cruise_hold.py: a run folder whose training finished is not trained again, its
  curve comes from Brax's evaluations in metrics.jsonl, and a cruise speed of 0 is refused."""
  import sys

  sys.path.insert(0, str(ROOT / "benchmarks"))
  import cruise_hold

  for name in cruise_hold.SETTINGS:
    run = tmp_path / f"roll_{name}"
    run.mkdir()
    (run / "timing.json").write_text(json.dumps({"finished": True}))
    (run / "metrics.jsonl").write_text(
      json.dumps({"step": 0, "wall_s": 70.04, "eval/episode_forward_speed": 10.0, "eval/avg_episode_length": 1000.0})
      + "\n"
      + json.dumps({"step": 5, "wall_s": 1.0, "train/loss": 3.0})
      + "\n"
      + json.dumps(
        {
          "step": 1000,
          "wall_s": 90.0,
          "eval/episode_forward_speed": 130.0,  # Brax's episode sum: 0.26 m/s over 500 steps
          "eval/avg_episode_length": 500.0,
          "eval/episode_reward/overspeed": -1.5,
        }
      )
      + "\n"
    )
  monkeypatch.setattr(cruise_hold.subprocess, "Popen", lambda *a, **k: pytest.fail("a finished run was trained again"))
  runs = cruise_hold.train_both(tmp_path, 0.25, "tiny", 0)
  assert set(runs) == {"cap", "hold"}
  assert cruise_hold.curve(runs["hold"]) == [
    {"step": 0, "wall_s": 70.0, "speed_m_s": 0.01, "episode_length": 1000.0, "overspeed": 0.0},
    {"step": 1000, "wall_s": 90.0, "speed_m_s": 0.26, "episode_length": 500.0, "overspeed": -1.5},
  ]
  assert not cruise_hold._finished(tmp_path / "absent")
  # A run stopped part-way resumes from its checkpoints; a fresh one trains with the settings.
  started = []

  class Started:
    def __init__(self, command, **kw):
      started.append(command)

    def wait(self):
      return 0

    returncode = 0

  (tmp_path / "roll_hold" / "timing.json").write_text(json.dumps({"finished": False}))
  (tmp_path / "roll_hold" / "checkpoints" / "000000000160").mkdir(parents=True)
  (tmp_path / "roll_cap" / "timing.json").unlink()
  monkeypatch.setattr(cruise_hold.subprocess, "Popen", Started)
  cruise_hold.train_both(tmp_path, 0.25, "tiny", 0)
  fresh, resumed = sorted(started, key=lambda c: "--resume" in c)
  assert fresh[fresh.index("--out") + 1] == str(tmp_path / "roll_cap") and "reward.target_speed_m_s=0.25" in fresh
  assert resumed[resumed.index("--resume") + 1] == str(tmp_path / "roll_hold") and "--set" not in resumed
  with pytest.raises(SystemExit):
    cruise_hold.main(["--speed", "0", "--out", str(tmp_path)])


def test_step_profile_times_every_program_in_the_same_rounds_and_splits_the_wrapped_step(monkeypatch):
  """benchmarks/step_profile.py: each round times one call of every program in turn (so a slow
  spell falls on all alike), the fastest round counts, and the shares of the wrapped step add to one."""
  import sys

  sys.path.insert(0, str(ROOT / "benchmarks"))
  import step_profile

  order = []
  ticks = iter([0, 1, 1, 3, 3, 4, 4, 5, 5, 9, 9, 11])  # a: 1, 1, 4 ticks; b: 2, 1, 2
  monkeypatch.setattr(step_profile.bench.time, "perf_counter", lambda: next(ticks) * 0.5)
  runs = {name: (lambda carry, name=name: order.append(name) or carry + 1) for name in ("a", "b")}
  carries = {"a": 0, "b": 10}
  per_call = step_profile.bench.time_in_rounds(runs, carries, calls=3)
  assert order == ["a", "b"] * 3 and carries == {"a": 3, "b": 13}
  assert per_call == {"a": 0.5, "b": 0.5}  # the fastest round of each
  row = {"env": "roll", "num_envs": 100, "repeat": 10, "model_draws": False}
  row["programs"] = {p: {"compile_s": 1.0} for p in (*step_profile.PROGRAMS, "mjcf physics")}
  row = step_profile.finish(row, {"physics": 0.8, "env": 0.9, "wrapped": 1.0, "mjcf physics": 0.96})
  assert row["programs"]["wrapped"]["s_per_control_step"] == pytest.approx(0.1)
  assert row["physics_vs_mjcf"] == pytest.approx(1.2)
  shares = (row["physics_share"], row["env_extra_share"], row["wrapper_share"])
  assert shares == pytest.approx((0.8, 0.1, 0.1)) and sum(shares) == pytest.approx(1.0)
  assert row["control_steps_per_s"]["wrapped"] == pytest.approx(1000.0)
  ant = {**row, "env": "ant", "control_steps_per_s": {"wrapped": 2000.0}, "programs": dict(row["programs"])}
  table = step_profile.format_table([ant, row])
  assert "| roll | 100 |" in table and "| 0.50 |" in table and "| 1.20 |" in table


def test_variant_evaluations_pool_their_seeds_by_episodes():
  """benchmarks/env_variants_eval.py (and flat_spheres_eval.py, which shares it): each
  policy's and variant's figures over all seeds, weighted by episodes; a match no row has is
  named in the error."""
  import sys

  sys.path.insert(0, str(ROOT / "benchmarks"))
  import env_variants_eval as eve
  import flat_spheres_eval as fse

  assert fse.pooled is eve.pooled
  cap = "physics.max_contact_points=4"
  rows = [
    {"policy": "a.npz", "variant": eve.NOMINAL, "episodes": 32, "forward_speed_m_s": 0.4, "fall_rate": 0.25},
    {"policy": "a.npz", "variant": eve.NOMINAL, "episodes": 96, "forward_speed_m_s": 0.8, "fall_rate": 0.0},
    {"policy": "a.npz", "variant": cap, "episodes": 10, "forward_speed_m_s": 0.5, "fall_rate": 0.1},
    {"policy": "b.npz", "variant": cap, "episodes": 10, "forward_speed_m_s": 0.1, "fall_rate": 1.0},
  ]
  nominal = {"episodes": 128, "forward_speed_m_s": pytest.approx(0.7), "falls": 8}
  assert eve.pooled(rows, policy="a.npz", variant=eve.variant_name("")) == nominal
  assert eve.pooled(rows, policy="a.npz", variant=cap) == {
    "episodes": 10,
    "forward_speed_m_s": pytest.approx(0.5),
    "falls": 1,
  }
  assert eve.pooled(rows, variant=cap)["episodes"] == 20
  with pytest.raises(ValueError, match="c.npz"):
    eve.pooled(rows, policy="c.npz")
  # A variant's bad key is named, with the valid ones, before anything compiles.
  with pytest.raises(ValueError, match=r"'physics\.max_contact_pointz'.*physics\.max_contact_points"):
    eve.evaluate_policy(str(ROOT / "policies" / "roll_cpu.npz"), ["physics.max_contact_pointz=4"], 1, [0], 0.1)
