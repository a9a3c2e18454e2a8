"""`tars3d terrain-transfer`: a run's policy on rough ground, beside the paper's Table I."""

import json

import numpy as np
import pytest

from tars3d_mjx import constants as c
from tars3d_mjx import terrain_transfer


def test_the_paper_table_and_bad_amplitudes():
  assert [terrain_transfer.paper_outcome(a) for a in terrain_transfer.AMPLITUDES_M] == [
    "-",
    "-",
    "stable rolling",
    "~25 %",
    "~25 %",
    "failure",
  ]
  with pytest.raises(ValueError, match=r"terrain amplitude 1.0 m is not in \[0, 0.05\] m"):
    terrain_transfer.check_amplitudes([0.01, 1.0])
  with pytest.raises(ValueError, match=r"terrain amplitude -0.01 m"):
    terrain_transfer.check_amplitudes([-0.01])


def test_a_flat_run_on_rough_ground_through_the_cli(tiny_roll_run, tmp_path, capsys):
  """The tiny roll run (trained on the plane) at +-1 cm: one row with its success, speed and
  drift, the paper's outcome beside it; JSON, markdown and plot written."""
  from tars3d_mjx import cli, evaluate

  out = tmp_path / "transfer.json"
  args = ["terrain-transfer", str(tiny_roll_run), "--amplitudes", "0.01", "--episodes", "2", "--seconds", "0.3"]
  args += ["--json", str(out), "--markdown", str(tmp_path / "t.md"), "--plot", str(tmp_path / "t.png")]
  assert cli.main(args) == 0
  table = json.loads(out.read_text())
  (row,) = table["rows"]
  assert (row["task"], row["trained_on"], row["paper"], row["episodes"]) == ("roll", "flat", "stable rolling", 2)
  assert row["amplitude_over_l0"] == pytest.approx(0.01 / c.PAPER_LEG_LENGTH_M)
  assert 0 <= row["success_rate"] <= 1 and np.isfinite(row["forward_speed_m_s"])
  # The same figures as `tars3d eval --terrain-amplitude 0.01` of that run.
  plain = evaluate.evaluate(tiny_roll_run, episodes=2, seconds=0.3, terrain_amplitude_m=0.01)
  assert row["forward_speed_m_s"] == pytest.approx(plain["forward_speed_m_s"], abs=1e-6)
  assert row["success_rate"] == pytest.approx(plain["success_rate"])
  assert "| +-1 cm | 0.081 |" in (tmp_path / "t.md").read_text()
  assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"
  assert "stable rolling" in capsys.readouterr().out
  with pytest.raises(SystemExit, match=r"tars3d terrain-transfer: .*nowhere is not a run directory"):
    cli.main(["terrain-transfer", str(tmp_path / "nowhere")])
