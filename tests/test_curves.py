"""`tars3d plot`: per-step curves from Brax's episode sums, a cut last line, clear errors."""

import json

import pytest

from tars3d_mjx import cli, curves


def _write(tmp_path, rows, tail=""):
  (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows) + tail)


def test_series_divide_episode_sums_by_the_episode_length(tmp_path):
  rows = [
    {
      "step": 0,
      "eval/episode_reward": 10.0,
      "eval/episode_forward_speed": 50.0,
      "eval/avg_episode_length": 1000.0,
      "eval/episode_reward/alive": 500.0,
    },
    {
      "step": 100,
      "episode/sum_reward": 7.0,
      "episode/forward_speed": 30.0,
      "episode/length": 200.0,
      "episode/learning_rate": 3e-4,
      "episode/kl_mean": 0.01,
    },
    {
      "step": 200,
      "eval/episode_reward": 20.0,
      "eval/episode_forward_speed": 300.0,
      "eval/avg_episode_length": 500.0,
      "eval/episode_reward/alive": 250.0,
    },
  ]
  _write(tmp_path, rows, tail='{"step": 300, "eval/ep')  # a row cut by a kill mid-write
  s = curves.series(curves.read_rows(tmp_path))
  assert s["eval speed"] == ([0, 200], [0.05, 0.6])
  assert s["train speed"] == ([100], [0.15])
  assert s["term alive"] == ([0, 200], [0.5, 0.5])
  assert s["learning rate"] == ([100], [3e-4]) and s["kl"] == ([100], [0.01])
  assert "term spin" not in s  # not logged, not drawn
  path = curves.plot(tmp_path)
  assert path == tmp_path / "curves.png" and path.read_bytes()[:4] == b"\x89PNG"


def test_plot_errors_name_the_run(tmp_path, capsys):
  with pytest.raises(SystemExit, match=r"^tars3d plot: .*metrics.jsonl not found: .* is not a training run"):
    cli.main(["plot", str(tmp_path)])
  _write(tmp_path, [{"step": 0, "other": 1}])
  with pytest.raises(SystemExit, match=r"no evaluation or training rows to plot"):
    cli.main(["plot", str(tmp_path)])
  (tmp_path / "metrics.jsonl").write_text('{"step": 0,\n{"step": 1}\n')
  with pytest.raises(json.JSONDecodeError):  # a broken line before the last is not a cut write
    curves.read_rows(tmp_path)


def test_plot_a_trained_run(tiny_roll_run, tmp_path, capsys):
  out = tmp_path / "c.png"
  assert cli.main(["plot", str(tiny_roll_run), "-o", str(out)]) == 0
  assert out.read_bytes()[:4] == b"\x89PNG" and str(out) in capsys.readouterr().out
  s = curves.series(curves.read_rows(tiny_roll_run))
  # The tiny run's epochs are too short for Brax's training-episode rows: its evaluations only.
  assert len(s["eval speed"][0]) == 4 and "term alive" in s and "eval length" in s


def test_figures_are_palette_pngs_that_keep_the_plot(tmp_path):
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import numpy as np
  from PIL import Image

  from tars3d_mjx.io import atomic_save_figure

  fig, ax = plt.subplots(figsize=(4, 3))
  ax.plot([0, 1], [0, 1], color="tab:orange", lw=4)
  rgba = tmp_path / "rgba.png"
  fig.savefig(rgba, dpi=120)
  atomic_save_figure(fig, tmp_path / "fig.png")
  image = Image.open(tmp_path / "fig.png")
  assert image.format == "PNG" and image.mode == "P"
  # Each pixel within a few levels of matplotlib's own rendering: the palette holds the plot's colours.
  ours = np.asarray(image.convert("RGB"), dtype=int)
  theirs = np.asarray(Image.open(rgba).convert("RGB"), dtype=int)
  assert ours.shape == theirs.shape and np.abs(ours - theirs).max() <= 8
  assert (tmp_path / "fig.png").stat().st_size < rgba.stat().st_size
