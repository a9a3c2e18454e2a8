"""The `tars3d` CLI: bench writes its JSON table; bad input is named."""

import json

import pytest

from tars3d_mjx import cli


def test_bench_writes_json(tmp_path, capsys):
  out = tmp_path / "bench.json"
  assert (
    cli.main(
      ["bench", "--envs", "walk", "--num-envs", "4", "--steps", "2", "--calls", "1", "--no-ant", "--json", str(out)]
    )
    == 0
  )
  rows = json.loads(out.read_text())["rows"]
  assert [r["env"] for r in rows] == ["walk"]
  assert rows[0]["physics_steps_per_s"] == pytest.approx(rows[0]["control_steps_per_s"] * 5)
  assert rows[0]["physics_steps_per_s"] > 0
  assert "phys steps/s" in capsys.readouterr().out


def test_bench_unknown_env():
  with pytest.raises(SystemExit, match="valid env names: walk, roll, terrain"):
    cli.main(["bench", "--envs", "fly", "--no-ant"])


def test_bench_json_keeps_rows_measured_before_a_cut(tmp_path, monkeypatch):
  # A `timeout` on the GPU machine may cut the bench mid-table: the JSON holds every row finished.
  from tars3d_mjx import bench

  def fake_bench_env(name, num_envs, *args, **kwargs):
    if name == "roll":
      raise KeyboardInterrupt  # stands for the kill
    return bench.BenchRow(name, num_envs, 5, 1.0, 100.0, 500.0 if name == "ant" else 300.0, wall_s=2.0)

  monkeypatch.setattr(bench, "bench_env", fake_bench_env)
  out = tmp_path / "bench.json"
  with pytest.raises(KeyboardInterrupt):
    cli.main(["bench", "--envs", "walk", "roll", "--num-envs", "4", "--json", str(out)])
  rows = json.loads(out.read_text())["rows"]
  assert [r["env"] for r in rows] == ["ant", "walk"]
  assert rows[1]["ratio_to_ant"] == pytest.approx(0.6)


def test_help_and_the_parser_do_not_import_jax():
  import subprocess
  import sys

  code = (
    "import sys; from tars3d_mjx import cli; cli.build_parser().format_help(); "
    "print(sorted(m for m in ('jax', 'mujoco', 'brax') if m in sys.modules))"
  )
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  assert out.stdout.strip() == "[]"


def test_building_an_env_prints_nothing_about_optional_backends():
  import subprocess
  import sys

  code = "import tars3d_mjx; tars3d_mjx.make_env('roll')"
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  assert "warp" not in out.stdout.lower() and "warp" not in out.stderr.lower(), out.stdout + out.stderr


def test_user_mistakes_end_in_one_line(tmp_path):
  with pytest.raises(SystemExit, match=r"^tars3d export: no complete checkpoint in .*nowhere/checkpoints$"):
    cli.main(["export", str(tmp_path / "nowhere")])
  with pytest.raises(SystemExit, match=r"--timesteps 0 must be at least 1"):
    cli.main(["train", "--timesteps", "0"])
  with pytest.raises(SystemExit, match=r"--resume .*: --task, --size cannot apply"):
    cli.main(["train", "--resume", str(tmp_path), "--task", "walk", "--size", "tiny"])
  with pytest.raises(SystemExit, match=r"tars3d train: .*'reward.scales.alive' must be a finite number, got nan"):
    cli.main(["train", "--size", "tiny", "--out", str(tmp_path / "r"), "--set", "reward.scales.alive=nan"])
  assert not (tmp_path / "r").exists()  # nothing half-made


def test_summary_names_the_next_commands():
  text = cli.summary_text(
    {
      "run_dir": "runs/roll",
      "step": 10,
      "total_steps": 10,
      "wall_s": 60.0,
      "last_eval": {"eval/mean_forward_speed_m_s": 0.41, "eval/avg_episode_length": 1000.0},
    }
  )
  assert "0.410 m/s" in text and "tars3d eval runs/roll" in text and "tars3d export runs/roll" in text
  assert "tensorboard --logdir runs/roll/tb" in text


def test_a_measuring_process_gives_its_last_json_line_or_fails_naming_what(capsys):
  import sys

  from tars3d_mjx import bench

  ok = [sys.executable, "-c", "print('compiling ...'); print('{\"s\": 1.5}')"]
  assert bench.child_json(ok, "fast") == {"s": 1.5}
  bad = [sys.executable, "-c", "import sys; sys.stderr.write('no such env'); sys.exit(3)"]
  with pytest.raises(SystemExit, match=r"slow: the measuring process failed \(exit 3\)"):
    bench.child_json(bad, "slow")
  assert "no such env" in capsys.readouterr().err


def test_settings_table_has_a_row_per_setting_in_order_formatted_per_column():
  from tars3d_mjx import bench

  rows = {"before": {"s": 45.51, "n": 99}, "beside": {"s": 26.66, "n": 98}}
  table = bench.settings_table(rows, [("s", "start-up (s)", ".1f"), ("n", "programs", "d")])
  assert table.splitlines() == [
    "| setting | start-up (s) | programs |",
    "| --- | ---: | ---: |",
    "| before | 45.5 | 99 |",
    "| beside | 26.7 | 98 |",
  ]


def test_an_env_spec_names_a_task_and_its_config_overrides():
  """`bench.make_env` builds what the benchmark scripts name: a task, or a task with overrides
  (`roll:physics.max_contact_points=4`), with its substeps per control step; a bad key is named."""
  from tars3d_mjx import bench

  env, substeps = bench.make_env("roll")
  assert env.config.physics.max_contact_points == 8 and substeps == env.n_substeps
  variant, _ = bench.make_env("roll:physics.max_contact_points=4,physics.solver_iterations=2")
  assert variant.config.physics.max_contact_points == 4 and variant.config.physics.solver_iterations == 2
  with pytest.raises(ValueError, match="unknown Roll config key .physics.no_such_key."):
    bench.make_env("roll:physics.no_such_key=1")
