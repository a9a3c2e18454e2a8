"""The reward-weight sweep's grid and its up-front validation (no training here)."""

import importlib.util
import pathlib

import pytest

spec = importlib.util.spec_from_file_location("sweep", pathlib.Path(__file__).parents[1] / "train" / "sweep.py")
sweep = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sweep)


def test_grid_and_names():
  runs = sweep.grid(["reward.scales.spin=0.0,0.3", "reward.scales.heading=1"])
  assert runs == [
    {"reward.scales.spin": 0.0, "reward.scales.heading": 1},
    {"reward.scales.spin": 0.3, "reward.scales.heading": 1},
  ]
  assert sweep.run_name(runs[1]) == "spin=0.3_heading=1"


def test_bad_key_fails_before_any_run(tmp_path):
  with pytest.raises(ValueError, match="unknown roll env config key 'reward.scales.spinn'"):
    sweep.main(["--task", "roll", "--grid", "reward.scales.spin=0.1", "reward.scales.spinn=1", "--out", str(tmp_path)])
  assert not any(tmp_path.iterdir())
