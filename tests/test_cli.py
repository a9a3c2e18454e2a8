"""The `tars3d` CLI: bench writes its JSON table; bad input is named."""

import json

import pytest

from tars3d_mjx import cli


def test_bench_writes_json(tmp_path, capsys):
  out = tmp_path / "bench.json"
  assert cli.main(["bench", "--envs", "walk", "--num-envs", "2", "--steps", "2", "--calls", "1",
                   "--no-ant", "--json", str(out)]) == 0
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
