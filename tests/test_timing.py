"""The timing breakdown of a training run: written, and showing that nothing compiles again
after the second epoch or in the evaluations after the first two."""

import json
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tars3d_mjx import rundir, timing


def test_phase_timer_counts_the_compilations_of_each_phase():
  timer = timing.PhaseTimer()
  f = jax.jit(lambda x: jnp.sin(x) * 3.0 + 1.25)
  f(np.ones(3, np.float32)).block_until_ready()
  first = timer.end("epoch")
  f(np.ones(3, np.float32)).block_until_ready()  # the same shapes: no new program
  second = timer.end("epoch")
  f(np.ones(4, np.float32)).block_until_ready()  # a new shape: compiled again
  third = timer.end("eval")
  timer.close()
  f(np.ones(5, np.float32)).block_until_ready()  # a closed timer counts nothing
  assert (first["compiles"], second["compiles"], third["compiles"]) == (1, 0, 1)
  assert timer.summary()["epoch_compiles"] == [1, 0] and timer.summary()["compiles"] == 2
  assert timer.pop_fields() == {
    "timing/epoch_s": second["s"],
    "timing/epoch_compiles": 0,
    "timing/eval_s": third["s"],
    "timing/eval_compiles": 1,
  }
  with pytest.raises(
    ValueError, match=r"unknown phase 'compile'; phases: critic_warmup, startup, epoch, checkpoint, eval"
  ):
    timer.end("compile")
  assert "XLA compilation" in timing.describe(timer.summary())


def test_the_start_up_and_first_epoch_are_split_into_compiling_tracing_and_lowering():
  timer = timing.PhaseTimer()
  f = jax.jit(lambda x: jnp.cos(x) * 2.0 - 0.75)
  f(np.ones(3, np.float32)).block_until_ready()
  timer.end("startup")
  f(np.ones(3, np.float32)).block_until_ready()  # compiled already: nothing traced
  timer.end("epoch")
  f(np.ones(6, np.float32)).block_until_ready()
  timer.end("epoch")
  timer.close()
  summary = timer.summary()
  assert set(summary["split"]) == {"startup 0", "epoch 0"}  # the later epochs are not split
  start, epoch = summary["split"]["startup 0"], summary["split"]["epoch 0"]
  assert start["trace_s"] > 0 and start["lower_s"] > 0 and start["compile_s"] > 0
  assert start["trace_s"] + start["lower_s"] + start["compile_s"] <= start["s"]
  assert epoch["trace_s"] == epoch["lower_s"] == epoch["compile_s"] == 0
  assert summary["trace_s"] > start["trace_s"]  # the third call traced its new shape


def test_the_record_names_the_slowest_programs_and_the_phase_each_compiled_in():
  timer = timing.PhaseTimer()
  small = jax.jit(lambda x: x + 1.0)
  small(np.ones(2, np.float32)).block_until_ready()
  timer.end("startup")

  def big(x):
    for i in range(60):
      x = jnp.tanh(x @ x.T[:, :8] + i) if x.shape[1] == 8 else x
    return x

  jax.jit(big)(np.ones((8, 8), np.float32)).block_until_ready()
  slowest = timer.summary()["slowest_compiles"]
  assert [r["program"] for r in slowest] == ["jit(big)", "jit(<lambda>)"]
  assert slowest[0]["phase"] == "running" and slowest[1]["phase"] == "startup 0"
  assert slowest[0]["s"] >= slowest[1]["s"] > 0
  timer.end("epoch")
  assert timer.summary()["slowest_compiles"][0]["phase"] == "epoch 0"
  for i in range(timing.SLOWEST + 3):
    jax.jit(lambda x, i=i: x * i)(np.ones(i + 1, np.float32)).block_until_ready()
  assert len(timer.summary()["slowest_compiles"]) == timing.SLOWEST
  timer.close()


def test_each_slow_compilation_names_the_thread_that_asked_for_it():
  import threading

  timer = timing.PhaseTimer()
  jax.jit(lambda x: x * 2.5 - 0.5)(np.ones(7, np.float32)).block_until_ready()
  worker = threading.Thread(
    target=lambda: jax.jit(lambda x: x * 3.5 + 0.5)(np.ones(9, np.float32)).block_until_ready(),
    name="tars3d-first-reset",
  )
  worker.start()
  worker.join()
  timer.end("startup")
  timer.close()
  threads = {r["thread"] for r in timer.summary()["slowest_compiles"]}
  assert threads == {threading.current_thread().name, "tars3d-first-reset"}


def test_the_timing_record_is_rewritten_as_each_phase_ends_so_a_stopped_run_keeps_it(tmp_path):
  earlier = {"startup_s": 1.0, "epoch_s": [2.0], "finished": True}
  rundir.write_timing(tmp_path, earlier)  # a first session; this one resumes
  session = len(rundir.timing_sessions(tmp_path))
  timer = timing.PhaseTimer(on_end=lambda s: rundir.write_timing(tmp_path, s, session))
  timer.end("startup")
  first, partial = rundir.timing_sessions(tmp_path)
  assert first == earlier and partial["startup_s"] is not None and partial["epoch_s"] == []
  assert partial["finished"] is False
  timer.end("epoch")
  timer.end("epoch")  # the run is stopped here: its record holds both epochs
  assert [len(s["epoch_s"]) for s in rundir.timing_sessions(tmp_path)] == [1, 2]
  rundir.write_timing(tmp_path, timer.finish(), session)
  sessions = rundir.timing_sessions(tmp_path)
  assert len(sessions) == 2 and sessions[1]["finished"] is True and len(sessions[1]["epoch_s"]) == 2


def test_training_writes_its_timing_and_compiles_nothing_after_the_second_epoch(tiny_roll_run):
  (session,) = json.loads((tiny_roll_run / rundir.TIMING_FILE).read_text())
  assert session["finished"] is True and session["clock"] == "call"  # trained by training.train itself
  epochs = len(session["epoch_s"])
  assert epochs == 3 == len(session["eval_s"]) == len(session["checkpoint_s"])
  assert session["startup_s"] > 0 and session["compiles"] > 0 and all(t > 0 for t in session["epoch_s"])
  # The first two epochs compile (the second again: the state the first returns differs in
  # weak types); the evaluation of the starting policy compiles the evaluator beside the first
  # epoch (counted in it). Nothing after that.
  assert session["epoch_compiles"][2:] == [0] * (epochs - 2)
  assert session["eval_compiles"][1:] == [0] * (epochs - 1)
  rows = [json.loads(line) for line in (tiny_roll_run / rundir.METRICS_FILE).read_text().splitlines()]
  evals = [r for r in rows if "eval/episode_reward" in r]
  assert [r["timing/epoch_compiles"] for r in evals[1:]] == session["epoch_compiles"]
  assert evals[0]["timing/startup_s"] == pytest.approx(session["startup_s"], abs=1e-3)


def test_the_process_start_is_when_python_started_not_when_it_is_asked():
  import subprocess
  import sys

  code = "import time; time.sleep(1.5); from tars3d_mjx import timing; print(time.time() - timing.process_start_time())"
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
  assert 1.5 <= float(out.stdout.strip().splitlines()[-1]) < 60


def test_tars3d_train_starts_the_runs_clock_at_the_process_start(monkeypatch, tmp_path):
  """The start-up and every `wall_s` of `tars3d train` count Python's imports too."""
  from tars3d_mjx import cli, training

  seen = {}

  def fake_train(task, out, env, ppo, **kwargs):
    seen.update(kwargs)
    return {"run_dir": out, "step": 0, "total_steps": 0}

  monkeypatch.setattr(training, "train", fake_train)
  assert cli.main(["train", "--size", "tiny", "--out", str(tmp_path / "run")]) == 0
  assert seen["t_launch"] == timing.process_start_time() is not None
  assert seen["t_launch"] < time.time() - 0.5  # this test process started before this test
