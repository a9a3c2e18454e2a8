"""`tars3d sweep`: the grid, names and plan, and a 2-point sweep interrupted and resumed.

The points are the tiny roll config of the session's tiny run (conftest), so their programs
come from the session's compilation cache."""

import json

from conftest import TINY_RUN_PPO
import pytest

from tars3d_mjx import rundir, sweep


def test_grid_random_and_collision_free_names():
  points = sweep.grid(["reward.scales.spin=0.0,0.3", "reward.scales.heading=1"])
  assert points == [
    {"reward.scales.spin": 0.0, "reward.scales.heading": 1},
    {"reward.scales.spin": 0.3, "reward.scales.heading": 1},
  ]
  assert sweep.point_name(points[1], 0).startswith("spin=0.3_heading=1_s0_")
  # Keys ending alike and values printing alike still name different points.
  a = sweep.point_name({"reward.scales.up": 0.1}, 0)
  b = sweep.point_name({"obs.up": 0.1}, 0)
  assert a != b and len({sweep.point_name(p, s) for p in points for s in (0, 1)}) == 4
  drawn = sweep.random_points(["reward.scales.spin=0:1", "task.heading_offset_deg=-30:30"], 5, seed=3)
  assert drawn == sweep.random_points(["reward.scales.spin=0:1", "task.heading_offset_deg=-30:30"], 5, seed=3)
  assert all(0 <= p["reward.scales.spin"] <= 1 and -30 <= p["task.heading_offset_deg"] <= 30 for p in drawn)
  with pytest.raises(ValueError, match="is not KEY=LOW:HIGH"):
    sweep.random_points(["reward.scales.spin=1"], 2)


def test_bad_settings_fail_before_any_run(tmp_path):
  with pytest.raises(ValueError, match="unknown roll env config key 'reward.scales.spinn'"):
    sweep.run_sweep("roll", tmp_path / "s", [{"reward.scales.spinn": 1}], size="tiny", progress=False)
  with pytest.raises(ValueError, match="unknown PPO config key"):
    sweep.run_sweep("roll", tmp_path / "s", [{}], ppo={"entropy": 1}, size="tiny", progress=False)
  with pytest.raises(ValueError, match="use --seeds"):
    sweep.run_sweep("roll", tmp_path / "s", [{}], ppo={"seed": 1}, size="tiny", progress=False)
  assert not (tmp_path / "s").exists()


def test_ppo_settings_are_sweep_axes_too(tmp_path):
  points = sweep.grid(["ppo.num_updates_per_batch=4,8", "reward.scales.spin=0.1"])
  the_plan = sweep.plan("roll", points, 1, {"desired_kl": 0.02}, "tiny")
  first = the_plan["points"][0]
  assert first["env"] == {"reward.scales.spin": 0.1} and first["ppo"] == {"num_updates_per_batch": 4}
  assert first["name"].startswith("num_updates_per_batch=4_spin=0.1_s0_")
  assert sweep.point_ppo(first, the_plan["ppo"]) == {"desired_kl": 0.02, "num_updates_per_batch": 4, "seed": 0}
  cmd = sweep._train_command("roll", tmp_path / "p", the_plan["points"][1], "tiny", the_plan["ppo"])
  assert cmd[cmd.index("--ppo") + 1 :] == ["desired_kl=0.02", "num_updates_per_batch=8"]
  assert cmd[cmd.index("--set") + 1 : cmd.index("--ppo")] == ["reward.scales.spin=0.1"]
  # An env-only sweep's plan has no "ppo" per point: plans written before PPO axes still resume.
  assert "ppo" not in sweep.plan("roll", [{"reward.scales.spin": 0.1}], 1, {}, "tiny")["points"][0]
  with pytest.raises(ValueError, match="unknown PPO config key 'num_update'"):
    sweep.plan("roll", [{"ppo.num_update": 8}], 1, {}, "tiny")
  with pytest.raises(ValueError, match="desired_kl given both as --ppo and as a sweep axis"):
    sweep.plan("roll", [{"ppo.desired_kl": 0.05}], 1, {"desired_kl": 0.02}, "tiny")
  with pytest.raises(ValueError, match="use --seeds"):
    sweep.plan("roll", [{"ppo.seed": 3}], 1, {}, "tiny")
  # The table has a column per PPO axis.
  (tmp_path / "points" / first["name"]).mkdir(parents=True)
  (tmp_path / "points" / first["name"] / sweep.RESULT_FILE).write_text(json.dumps({**first, "gait": "roll"}))
  sweep.table(tmp_path, the_plan)
  header = (tmp_path / "results.md").read_text().splitlines()[2]
  assert "| reward.scales.spin | ppo.num_updates_per_batch | seed |" in header
  assert "| 0.1 | 4 | 0 | roll |" in (tmp_path / "results.md").read_text()


def test_a_sweep_interrupted_and_resumed_gives_the_table_of_an_uninterrupted_one(tmp_path, tiny_roll_run):
  args = dict(seeds=2, ppo=TINY_RUN_PPO, size="tiny", episodes=2, seconds=0.3, progress=False)
  # A non-reward key (the run's terrain seed, unused on the flat floor: the same program).
  points = [{"terrain.seed": 0}]
  part = sweep.run_sweep("roll", tmp_path / "part", points, stop_after=1, **args)
  assert len(part) == 1 and "1 of 2 points not done yet" in (tmp_path / "part" / "results.md").read_text()
  # Kill the second point after its first checkpoint: train one epoch, as a killed run leaves it.
  from tars3d_mjx import training

  plan = json.loads((tmp_path / "part" / sweep.PLAN_FILE).read_text())["points"]
  first_dir, run_dir = (tmp_path / "part" / "points" / p["name"] for p in plan)
  training.train(
    "roll",
    run_dir,
    plan[1]["env"],
    {**TINY_RUN_PPO, "num_timesteps": 160, "num_evals": 2, "seed": 1},
    size="tiny",
    progress=False,
  )
  run = rundir.read_run_config(run_dir)
  run["ppo_config"]["num_timesteps"], run["ppo_config"]["num_evals"] = (
    TINY_RUN_PPO["num_timesteps"],
    TINY_RUN_PPO["num_evals"],
  )
  (run_dir / rundir.CONFIG_FILE).write_text(json.dumps(run))  # the sweep's settings, one epoch done
  assert rundir.checkpoint_steps(run_dir)[-1] < rundir.checkpoint_steps(first_dir)[-1]
  resumed = sweep.run_sweep("roll", tmp_path / "part", points, **args)
  assert [r["name"] for r in resumed] == [p["name"] for p in plan]
  # The resumed point trained to the end of the plan, as the uninterrupted one did.
  assert rundir.checkpoint_steps(run_dir)[-1] == rundir.checkpoint_steps(first_dir)[-1]
  assert resumed[0] == part[0]  # the point done before the interruption: skipped, the same row
  for row in resumed:
    assert row["gait"] in ("fallen", "roll", "hop", "rock", "stuck", "asymmetric", "pacing", "walk", "other")
    assert row["env"] == {"terrain.seed": 0}
  table = (tmp_path / "part" / "results.csv").read_text().splitlines()
  assert table[0].startswith("terrain.seed,seed,gait,forward_speed_m_s") and len(table) == 3
  assert (tmp_path / "part" / "results.png").read_bytes()[:4] == b"\x89PNG"
  # A finished sweep run again does nothing; another plan in the same folder is refused.
  again = sweep.run_sweep("roll", tmp_path / "part", points, **args)
  assert again == resumed
  with pytest.raises(ValueError, match="holds another sweep"):
    sweep.run_sweep("roll", tmp_path / "part", [{"terrain.seed": 1}], **args)


def test_parallel_points_go_one_per_gpu_and_share_its_memory(monkeypatch):
  # Two GPUs, four processes: slots alternate between them, two per GPU, 40 % each.
  envs = [sweep.slot_env(k, 4, ["0", "1"]) for k in range(4)]
  assert [e["CUDA_VISIBLE_DEVICES"] for e in envs] == ["0", "1", "0", "1"]
  assert {e["XLA_PYTHON_CLIENT_MEM_FRACTION"] for e in envs} == {"0.400"}
  # One GPU (or a CPU): every process on it, 80 % split three ways; no device pinning on a CPU.
  assert sweep.slot_env(2, 3, ["0"]) == {"XLA_PYTHON_CLIENT_MEM_FRACTION": "0.267", "CUDA_VISIBLE_DEVICES": "0"}
  assert sweep.slot_env(0, 2, []) == {"XLA_PYTHON_CLIENT_MEM_FRACTION": "0.400"}
  # Two sweeps sharing the card: each splits its own share.
  monkeypatch.setenv(sweep.MEMORY_ENV, "0.3")
  assert sweep.slot_env(0, 3, ["0"])["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.100"
  for bad in ("0", "1.5", "half"):
    monkeypatch.setenv(sweep.MEMORY_ENV, bad)
    with pytest.raises(ValueError, match=f"TARS3D_SWEEP_MEMORY={bad!r}"):
      sweep.slot_env(0, 3, ["0"])
  monkeypatch.delenv(sweep.MEMORY_ENV)
  monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "2,5")
  assert sweep.visible_gpus() == ["2", "5"]
  monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "")
  assert sweep.visible_gpus() == []
