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
