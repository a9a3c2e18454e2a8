"""Training through the CLI: tiny PPO, SIGKILL after the first checkpoint, resume, eval."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

from conftest import TINY_RUN_PPO
import mujoco
import pytest

from tars3d_mjx import ppo_config, rundir, training

REPO = pathlib.Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"


def test_bad_overrides_fail_before_compiling(tmp_path):
  with pytest.raises(ValueError, match=r"unknown PPO config key 'num_env'.*num_envs"):
    training.train("roll", tmp_path / "r", ppo_overrides={"num_env": 8}, size="tiny", progress=False)
  with pytest.raises(ValueError, match=r"'learning_rate' expects float"):
    training.train("roll", tmp_path / "r", ppo_overrides={"learning_rate": "fast"}, size="tiny", progress=False)
  with pytest.raises(ValueError, match=r"unknown env 'hop'"):
    training.train("hop", tmp_path / "r", size="tiny", progress=False)

  with pytest.raises(ValueError, match=r"256 x 8 = 2048 is not a multiple of num_envs = 8192; e.g. batch_size=1024"):
    training.train(
      "roll", tmp_path / "r", ppo_overrides={"num_envs": 8192, "batch_size": 256}, size="full", progress=False
    )


def test_full_config_batch_follows_num_envs():
  """The full config's update is one 20-step unroll of every env in 8 minibatches (32 gradient
  steps per 164k samples for roll's 8192 envs, per 41k for walk's 2048); another env count keeps
  that shape unless batch_size is set."""
  for task, envs in (("roll", 8192), ("walk", 2048)):
    cfg = ppo_config.ppo_config(task, "full")
    assert (cfg.num_envs, cfg.batch_size * cfg.num_minibatches) == (envs, envs)
    ppo_config.check_batch(cfg)
    for num_envs, batch in ((8192, 1024), (4096, 512), (2048, 256), (1024, 128), (3000, 375)):
      cfg = ppo_config.ppo_config(task, "full")
      cfg.num_envs = num_envs
      ppo_config.fit_batch_to_envs(cfg, ppo_config.ppo_config(task, "full"))
      assert cfg.batch_size == batch
      ppo_config.check_batch(cfg)
  tiny = ppo_config.ppo_config("roll", "tiny")  # two unrolls of every env per update
  tiny.num_envs = 16
  ppo_config.fit_batch_to_envs(tiny, ppo_config.ppo_config("roll", "tiny"))
  assert tiny.batch_size * tiny.num_minibatches == 2 * 16
  cfg = ppo_config.ppo_config("roll", "full")
  cfg.num_envs = 1001  # 1001 envs in 8 minibatches of whole envs: none; the batch stays and check_batch fails
  ppo_config.fit_batch_to_envs(cfg, ppo_config.ppo_config("roll", "full"))
  assert cfg.batch_size == 1024
  with pytest.raises(ValueError, match=r"1024 x 8 = 8192 is not a multiple of num_envs = 1001"):
    ppo_config.check_batch(cfg)
  cfg.num_envs, cfg.batch_size = 1024, 128
  with pytest.raises(ValueError, match=r"num_envs = 1024 does not split over 3 devices"):
    ppo_config.check_batch(cfg, num_devices=3)


def test_walk_defaults_are_the_recipe_that_walked_on_the_h100():
  """walk: discounting 0.99 and progress capped at 0.25 m/s (the GPU walk policy's run config,
  benchmarks/results/walk_h100_config.json); roll and terrain keep IsaacLab's uncapped progress and 0.97."""
  import tars3d_mjx

  assert ppo_config.ppo_config("walk", "full").discounting == 0.99
  assert tars3d_mjx.default_config("walk").reward.target_speed_m_s == 0.25
  for task in ("roll", "terrain"):
    assert ppo_config.ppo_config(task, "full").discounting == 0.97
    assert tars3d_mjx.default_config(task).reward.target_speed_m_s == 0.0
  walk_e = json.loads((REPO / "benchmarks/results/walk_h100_config.json").read_text())
  assert walk_e["ppo_config"]["discounting"] == ppo_config.ppo_config("walk", "full").discounting
  assert walk_e["env_config"]["reward"]["target_speed_m_s"] == tars3d_mjx.default_config("walk").reward.target_speed_m_s


@pytest.mark.parametrize("task", ["roll", "walk"])
def test_runs_saved_before_a_key_existed_load_as_trained(task):
  """Runs saved before `termination.min_up_proj` (configs of two GPU runs, kept in tests/data):
  their envs rebuild without it (walk: no leg-axis fall, as trained), and today's defaults have it."""
  saved = json.loads((DATA / f"run_config_before_min_up_proj_{task}.json").read_text())
  assert "min_up_proj" not in saved["env_config"]["termination"]
  env = rundir.env_from_run(saved)
  assert env.config.termination.min_up_proj == 0.0
  import tars3d_mjx

  assert tars3d_mjx.default_config(saved["task"]).termination.min_up_proj == (0.5 if saved["task"] == "walk" else 0.0)
  # ... and the physics they trained in (implicitfast, 2 Newton iterations), not today's default.
  assert (env.mj_model.opt.integrator, env.mj_model.opt.iterations) == (mujoco.mjtIntegrator.mjINT_IMPLICITFAST, 2)
  assert env.mj_model.numeric("max_contact_points").data[0] == 8
  # Trained on the plane: on a heightfield (eval --terrain-amplitude) they stand on the spheres; a
  # run trained on the heightfield before the spheres came keeps the plates it trained on.
  assert env.config.physics.terrain_feet == "spheres"
  on_terrain = dict(saved, env_config=dict(saved["env_config"], scene="terrain"))
  old_terrain = rundir.env_from_run(on_terrain)
  assert old_terrain.config.physics.terrain_feet == "mesh"
  # ... every sphere, and by MJX's own heightfield collider where they trained on the heightfield.
  assert (env.config.physics.terrain_foot_spheres, old_terrain.heightfield_collider) == (5, "mjx")
  assert env.config.physics.heightfield_collider == "closed_form"
  today = tars3d_mjx.default_config(saved["task"]).physics
  assert (today.integrator, today.solver_iterations, today.terrain_feet) == ("euler", 1, "spheres")
  assert (today.terrain_foot_spheres, today.heightfield_collider) == (5, "closed_form")


def _count(x):
  """An Orbax-saved step counter: Brax keeps some as two uint32 halves."""
  return (int(x["hi"]) << 32) + int(x["lo"]) if isinstance(x, dict) else int(x)


def test_init_from_is_refused_where_it_cannot_apply(tmp_path, tiny_roll_run):
  with pytest.raises(ValueError, match=r"policy_layers=\(400, 200, 100\) differs from the source run's \(32, 32\)"):
    training.train(
      "terrain",
      tmp_path / "bad",
      ppo_overrides={"policy_layers": (400, 200, 100)},
      size="tiny",
      progress=False,
      init_from=tiny_roll_run,
    )
  from tars3d_mjx import cli

  with pytest.raises(SystemExit, match=r"--init-from starts a new run"):
    cli.main(["train", "--resume", str(tmp_path), "--init-from", str(tiny_roll_run)])
  with pytest.raises(FileNotFoundError, match=r"is .* a tars3d run directory"):
    training.train("terrain", tmp_path / "bad", size="tiny", progress=False, init_from=tmp_path / "nowhere")


def test_kill_resume(tmp_path, tiny_roll_run):
  """A run started from another run's policy (--init-from the session's tiny roll run), killed
  with SIGKILL inside its second checkpoint's write (Orbax done, no COMPLETE marker yet), resumed
  and killed again half-way through a metrics row, then resumed to the end. The same task and
  config as the source, so the processes load the source's compiled programs from the session's
  compilation cache. (Several devices and processes: tests/test_distributed.py.)"""
  SOURCE = tiny_roll_run
  run_dir = tmp_path / "run"
  env = dict(os.environ, PYTHONPATH=str(REPO))
  # The source's 3 epochs of 160 steps; killed as soon as the first checkpoint is complete.
  cmd = [
    sys.executable,
    "-m",
    "tars3d_mjx.cli",
    "train",
    "--task",
    "roll",
    "--size",
    "tiny",
    "--out",
    str(run_dir),
    "--ppo",
    *(f"{k}={v}" for k, v in TINY_RUN_PPO.items()),
    "--init-from",
    str(SOURCE),
  ]
  second = run_dir / "checkpoints" / f"{320:012d}"

  def kill_when(command, pause, ready, what):
    proc = subprocess.Popen(
      command, env=dict(env, **{rundir.FAULT_PAUSE_ENV: pause}), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 600
    while not ready():
      assert proc.poll() is None, f"training exited before {what}"
      assert time.time() < deadline, f"no {what} within 10 minutes"
      time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()

  # SIGKILL in the second checkpoint's write: Orbax has written it, its COMPLETE marker is not there.
  kill_when(cmd, "checkpoint:320", second.is_dir, "the second checkpoint")
  steps = rundir.checkpoint_steps(run_dir)
  assert steps == [160] and not (second / "COMPLETE").exists()
  saved = json.loads((run_dir / "checkpoints" / f"{steps[-1]:012d}" / "COMPLETE").read_text())
  # A half-written checkpoint (no COMPLETE marker) is not taken for the latest.
  (run_dir / "checkpoints" / f"{10**9:012d}").mkdir()
  assert rundir.checkpoint_steps(run_dir) == steps
  # The killed session's timing, up to the phase it was in.
  (killed,) = rundir.timing_sessions(run_dir)
  assert killed["finished"] is False and killed["startup_s"] > 0 and len(killed["epoch_s"]) >= 2

  # The first checkpoint went on from the source's policy: its network, and its normaliser
  # counting on from the source's samples (a fresh one would hold 160), with a fresh optimizer.
  src_step, src = rundir.load_checkpoint_tree(SOURCE)
  _, first = rundir.load_checkpoint_tree(run_dir, steps[0])
  assert _count(first["normalizer_params"]["count"]) == _count(src["normalizer_params"]["count"]) + 160
  assert _count(first["env_steps"]) == 160
  # A fresh optimizer: one epoch's Adam steps, where the source took three epochs of the same size.
  assert 3 * first["optimizer_state"]["1"]["count"] == src["optimizer_state"]["1"]["count"] > 0
  w, src_w = (t["params"]["policy"]["params"]["hidden_0"]["kernel"] for t in (first, src))
  assert w.shape == src_w.shape == (35, 32) and 0 < abs(w - src_w).max() < 0.5 * abs(src_w).max()
  assert rundir.read_run_config(run_dir)["init_from"] == {"run": str(SOURCE), "task": "roll", "step": src_step}

  before = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
  assert before and all(r["num_devices"] == 1 for r in before)
  assert all(r["step"] > 0 for r in before)  # Brax's evaluation before training sees the fresh policy: not logged
  # Resumed, and SIGKILL half-way through writing a metrics row of step 320.
  metrics = run_dir / "metrics.jsonl"
  resume_cmd = [sys.executable, "-m", "tars3d_mjx.cli", "train", "--resume", str(run_dir)]
  kill_when(
    resume_cmd,
    "metrics:320",
    lambda: not metrics.read_text().endswith("\n") and metrics.stat().st_size > 0,
    "a metrics row of step 320",
  )
  assert rundir.checkpoint_steps(run_dir) == [160]
  with pytest.raises(json.JSONDecodeError):
    json.loads(metrics.read_text().splitlines()[-1])  # the row cut short
  # Resumed as saved: the same programs as the session's tiny roll run, loaded from the cache.
  summary = training.train("walk", run_dir, resume=True, progress=False)
  assert rundir.read_run_config(run_dir)["task"] == "roll"  # the saved task, not the argument
  resumed_step, resumed_lr = summary["resumed_from"]
  assert resumed_step == steps[-1]
  assert resumed_lr == pytest.approx(saved["learning_rate"], rel=1e-6)
  assert rundir.checkpoint_steps(run_dir)[-1] == 480 == summary["step"]
  # Not a fresh optimizer: Adam's count went on from the killed run's (3 epochs' worth, not 2).
  _, last = rundir.load_checkpoint_tree(run_dir, 480)
  assert last["optimizer_state"]["1"]["count"] == 3 * first["optimizer_state"]["1"]["count"] > 0
  records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
  # Each evaluation row once, with its true step: the rows the killed run logged after its last
  # checkpoint were dropped on resume and logged again.
  eval_steps = [r["step"] for r in records if "eval/episode_reward" in r]
  assert eval_steps == sorted(set(eval_steps)) == [160, 320, 480]
  after = [r for r in records if r["step"] > steps[-1]]
  assert after and all(r["resumed_from_step"] == steps[-1] and r["num_devices"] == 1 for r in after)
  assert any("training/learning_rate" in r for r in after)
  # One timing record per session, the two killed ones kept, the last one complete.
  assert [s["finished"] for s in rundir.timing_sessions(run_dir)] == [False, False, True]


def test_resume_records_changed_settings(tmp_path, tiny_roll_run):
  """A longer horizon and a capped progress reward: settings that keep the saved state's shapes,
  and the reward's, may change on resume; config.json records them with the step they start at.
  (The tiny run is finished, so nothing trains here.)"""
  import shutil

  run_dir = tmp_path / "run"
  shutil.copytree(tiny_roll_run, run_dir)
  last = rundir.checkpoint_steps(run_dir)[-1]
  summary = training.train(
    "walk", run_dir, {"reward.target_speed_m_s": 0.3}, {"discounting": 0.98}, resume=True, progress=False
  )
  assert summary["step"] == last
  run = rundir.read_run_config(run_dir)
  assert run["task"] == "roll" and run["ppo_config"]["discounting"] == 0.98
  assert run["env_config"]["reward"]["target_speed_m_s"] == 0.3
  assert run["resume_overrides"] == [
    {"from_step": last, "ppo": {"discounting": 0.98}, "env": {"reward.target_speed_m_s": 0.3}}
  ]


def test_time_to_rolling_reads_the_recorded_h100_run(capsys, tmp_path):
  import importlib.util

  spec = importlib.util.spec_from_file_location("time_to_rolling", REPO / "benchmarks" / "time_to_rolling.py")
  ttr = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(ttr)
  records = [
    {"step": 0, "wall_s": 70.0, "eval/episode_forward_speed": 4.0, "eval/avg_episode_length": 1000.0},
    {
      "step": 10,
      "wall_s": 90.0,
      "eval/episode_forward_speed": 300.0,
      "eval/avg_episode_length": 500.0,
    },  # fast, but falls
    {"step": 20, "wall_s": 99.0},  # a training record
    {"step": 30, "wall_s": 120.0, "eval/episode_forward_speed": 460.0, "eval/avg_episode_length": 1000.0},
  ]
  hit = ttr.first_at_bar(records, 0.45, 0.95, 1000)
  assert (hit["step"], hit["wall_s"]) == (30, 120.0) and hit["speed_m_s"] == pytest.approx(0.46)
  assert ttr.first_at_bar(records, 0.5, 0.95, 1000) is None
  run = tmp_path / "roll_h200"  # the recorded run's log and config, as a run directory
  run.mkdir()
  for name, source in (("metrics.jsonl", "roll_h200_metrics.jsonl"), ("config.json", "roll_h200_config.json")):
    (run / name).write_text((REPO / "benchmarks/results" / source).read_text())
  ttr.main([str(run)])
  assert "| 0.466 m/s | 10,035,200 | 133 |" in capsys.readouterr().out


def test_resume_refuses_settings_that_change_the_state(tmp_path, capsys):
  from tars3d_mjx import cli

  with pytest.raises(SystemExit, match=r"num_envs cannot change on resume.*those that can: discounting"):
    cli.main(["train", "--resume", str(tmp_path), "--ppo", "num_envs=4"])
  with pytest.raises(SystemExit, match=r"num_timesteps cannot change on resume"):
    cli.main(["train", "--resume", str(tmp_path), "--timesteps", "1000"])
  with pytest.raises(SystemExit, match=r"termination.min_up_proj cannot change on resume.*only the reward's can"):
    cli.main(["train", "--resume", str(tmp_path), "--set", "termination.min_up_proj=0.1"])


def test_a_held_policy_gets_no_gradient_and_its_critic_does():
  """The critic warm-up's networks (`hold_policy`): a loss through both networks has zero
  gradient in every policy parameter and a non-zero one in the value function's; without
  `hold_policy` the policy's gradient is non-zero."""
  import jax
  import jax.numpy as jnp

  cfg = ppo_config.ppo_config("walk", "tiny")

  def grads(hold):
    nets = ppo_config.make_network_factory(cfg, hold_policy=hold)(8, 3)
    params = {
      "policy": nets.policy_network.init(jax.random.PRNGKey(0)),
      "value": nets.value_network.init(jax.random.PRNGKey(1)),
    }
    obs = jax.random.normal(jax.random.PRNGKey(2), (5, 8))

    def loss(p):
      return jnp.sum(nets.policy_network.apply(None, p["policy"], obs) ** 2) + jnp.sum(
        nets.value_network.apply(None, p["value"], obs) ** 2
      )

    return jax.grad(loss)(params)

  held, free = grads(True), grads(False)
  policy_norm = lambda g: sum(float(jnp.abs(x).sum()) for x in jax.tree_util.tree_leaves(g["policy"]))
  value_norm = lambda g: sum(float(jnp.abs(x).sum()) for x in jax.tree_util.tree_leaves(g["value"]))
  assert policy_norm(held) == 0.0 and value_norm(held) > 0.0
  assert policy_norm(free) > 0.0
  assert value_norm(free) == pytest.approx(value_norm(held))


def test_a_run_from_a_policy_file_first_trains_its_critic_on_the_held_policy(tmp_path, monkeypatch):
  """--init-from a policy file (no value function): before PPO's first update the run trains a
  critic on the file's policy; the policy comes out of the warm-up unchanged beside a value
  function, the normaliser has seen the warm-up's samples, and timing.json records the warm-up.
  A run started from a run directory (its critic trained) has none."""
  import numpy as np

  source = REPO / "policies" / "walk.npz"
  seen = {}
  warm_up = training.critic_warmup

  def recording(env, cfg, init_tree, num_devices, seed):
    warmed, speed = warm_up(env, cfg, init_tree, num_devices, seed)
    seen.update(init=init_tree, warmed=warmed, speed=speed)
    return warmed, speed

  monkeypatch.setattr(training, "critic_warmup", recording)
  run_dir = tmp_path / "walk"
  training.train("walk", run_dir, size="tiny", progress=False, init_from=source)

  init, warmed = seen["init"], seen["warmed"]
  assert "value" not in init["params"] and "value" in warmed["params"]
  for a, b in zip(jax_leaves(init["params"]["policy"]), jax_leaves(warmed["params"]["policy"]), strict=True):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  value = [np.asarray(x) for x in jax_leaves(warmed["params"]["value"])]
  assert all(np.isfinite(v).all() for v in value)
  count = warmed["normalizer_params"]["count"]
  count = (int(count["hi"]) << 32) + int(count["lo"]) if isinstance(count, dict) else int(count)
  assert count > training.POLICY_FILE_SAMPLES
  assert seen["speed"] is not None
  timing = json.loads((run_dir / "timing.json").read_text())
  times = timing[-1] if isinstance(timing, list) else timing
  assert times["critic_warmup_s"] > 0
  assert not training.needs_critic_warmup({"params": {"policy": {}, "value": {}}}, ppo_config.ppo_config("walk"))


def jax_leaves(tree):
  import jax

  return jax.tree_util.tree_leaves(tree)


def test_a_nominal_run_starts_a_randomized_one_with_its_critic_blind_to_the_privileged_values():
  """`--init-from` a run of the nominal env (critic on the observation alone, Brax's split sample
  count) into the randomized env (critic on {"state", "privileged_state"}): the value function's
  first kernel gains zero rows for the privileged values, so it gives the source's values; the
  normaliser keeps the source's statistics for the observation and mean 0, std 1 after it."""
  import numpy as np

  n, extra, hidden = 5, 3, 4
  rng = np.random.default_rng(0)

  def net(inputs):
    return {
      "params": {
        "hidden_0": {"kernel": rng.normal(size=(inputs, hidden)), "bias": rng.normal(size=hidden)},
        "hidden_1": {"kernel": rng.normal(size=(hidden, 1)), "bias": rng.normal(size=1)},
      }
    }

  count = 3 * 2**32 + 7
  source = {
    "params": {"policy": net(n), "value": net(n)},
    "normalizer_params": {
      "mean": rng.normal(size=n),
      "std": rng.uniform(0.5, 2, size=n),
      "summed_variance": rng.uniform(1, 2, size=n),
      "count": {"hi": np.uint32(3), "lo": np.uint32(7)},
    },
  }
  fresh = {"state": np.zeros(n), "privileged_state": np.zeros(n + extra)}
  template = {
    "params": {"policy": net(n), "value": net(n + extra)},
    "normalizer_params": {
      "mean": fresh,
      "std": fresh,
      "summed_variance": fresh,
      "count": {"hi": np.uint32(0), "lo": np.uint32(0)},
    },
    "env_steps": np.zeros(()),
  }
  full = training.complete_init_tree(template, source)
  kernel = full["params"]["value"]["params"]["hidden_0"]["kernel"]
  assert kernel.shape == (n + extra, hidden)
  np.testing.assert_array_equal(kernel[:n], source["params"]["value"]["params"]["hidden_0"]["kernel"])
  np.testing.assert_array_equal(kernel[n:], 0.0)
  x = rng.normal(size=n + extra)
  np.testing.assert_allclose(x @ kernel, x[:n] @ source["params"]["value"]["params"]["hidden_0"]["kernel"])
  assert full["params"]["policy"] is source["params"]["policy"]
  norm = full["normalizer_params"]
  np.testing.assert_array_equal(norm["mean"]["state"], source["normalizer_params"]["mean"])
  np.testing.assert_array_equal(norm["mean"]["privileged_state"][:n], source["normalizer_params"]["mean"])
  np.testing.assert_array_equal(norm["mean"]["privileged_state"][n:], 0.0)
  np.testing.assert_array_equal(norm["std"]["privileged_state"][n:], 1.0)
  np.testing.assert_allclose(norm["summed_variance"]["privileged_state"][n:], float(count))
  assert (int(norm["count"]["hi"]), int(norm["count"]["lo"])) == (3, 7)
  assert source["params"]["value"]["params"]["hidden_0"]["kernel"].shape == (n, hidden)  # the source is left as it was


def test_every_evaluation_beside_and_the_reset_first_log_and_checkpoint_what_the_default_does(tmp_path, tiny_roll_run):
  """`every_evaluation_beside`: each evaluation runs beside the epoch after it; `reset_beside=False`:
  Brax's first reset of the envs compiles and runs before the rest of the start-up. The run logs
  the same evaluations (steps, scores) in the same order as the session's tiny run, which
  evaluated before each epoch and compiled its first reset beside the start-up, and keeps the same
  checkpoints: each written after its evaluation's row, the last one after training."""
  import numpy as np

  run_dir = tmp_path / "beside"
  summary = training.train(
    "roll",
    run_dir,
    ppo_overrides=TINY_RUN_PPO,
    size="tiny",
    progress=False,
    every_evaluation_beside=True,
    reset_beside=False,
  )

  def evaluations(run):
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    return [r for r in rows if "eval/episode_reward" in r]

  mine, theirs = evaluations(run_dir), evaluations(tiny_roll_run)
  assert [r["step"] for r in mine] == [r["step"] for r in theirs] == [0, 160, 320, 480]
  for a, b in zip(mine, theirs, strict=True):
    for key in ("eval/episode_reward", "eval/episode_forward_speed", "eval/avg_episode_length"):
      np.testing.assert_allclose(a[key], b[key], rtol=1e-5, err_msg=f"{key} at step {a['step']}")
  assert all(r["timing/eval_beside_s"] > 0 for r in mine[1:])  # every evaluation after an epoch ran beside
  assert "timing/eval_beside_s" not in mine[0]
  assert [r["wall_s"] for r in mine] == sorted(r["wall_s"] for r in mine)
  assert rundir.checkpoint_steps(run_dir) == rundir.checkpoint_steps(tiny_roll_run) == [160, 320, 480]
  assert summary["step"] == 480
  assert summary["metrics"]["eval/episode_reward"] == pytest.approx(theirs[-1]["eval/episode_reward"], rel=1e-5)
