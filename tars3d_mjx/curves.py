"""Training curves of a run directory, from its `metrics.jsonl`, as one PNG (`tars3d plot`).

Brax logs episode sums: `eval/episode_forward_speed` and `eval/episode_reward/<term>` add a
per-step quantity over each episode, so the curves divide them by the mean episode length
(`eval/avg_episode_length`; `episode/length` for the training rows) to show per-step values:
forward speed in m/s and each reward term per control step.
"""

from __future__ import annotations

import json
import math
import pathlib

from tars3d_mjx import rewards, rundir

PANELS = (
  "forward speed (m/s)",
  "episode reward",
  "reward terms per step",
  "episode length (steps)",
  "learning rate",
  "KL",
)
LOG_SCALE = ("learning rate", "KL")


def read_rows(run_dir) -> list[dict]:
  """The rows of a run's metrics.jsonl (evaluations and training logs), in file order."""
  path = pathlib.Path(run_dir) / rundir.METRICS_FILE
  if not path.exists():
    raise FileNotFoundError(f"{path} not found: {run_dir} is not a training run directory (no metrics yet?)")
  rows = []
  lines = path.read_text().splitlines()
  for number, line in enumerate(lines, 1):
    if not line.strip():
      continue
    try:
      rows.append(json.loads(line))
    except json.JSONDecodeError:  # a last line cut by a kill mid-write: the rows before it stand
      if number != len(lines):
        raise
  return rows


def _per_step(row: dict, total_key: str, length_key: str) -> float | None:
  total, length = row.get(total_key), row.get(length_key)
  if total is None or not length:
    return None
  return float(total) / max(float(length), 1.0)


def series(rows: list[dict]) -> dict:
  """{curve name: (steps, values)} of every curve the plot draws; absent curves are left out."""
  ev = [r for r in rows if "eval/episode_reward" in r]
  tr = [r for r in rows if "episode/sum_reward" in r or "episode/learning_rate" in r]
  out = {}

  def add(name, source, value):
    pts = [(r["step"], value(r)) for r in source]
    pts = [(s, v) for s, v in pts if v is not None and math.isfinite(v)]
    if pts:
      out[name] = ([s for s, _ in pts], [v for _, v in pts])

  add("eval speed", ev, lambda r: _per_step(r, "eval/episode_forward_speed", "eval/avg_episode_length"))
  add("train speed", tr, lambda r: _per_step(r, "episode/forward_speed", "episode/length"))
  add("eval reward", ev, lambda r: r.get("eval/episode_reward"))
  add("train reward", tr, lambda r: r.get("episode/sum_reward"))
  for term in rewards.TERM_NAMES + rewards.MODE_TERM_NAMES:  # those a run does not log are left out
    add(f"term {term}", ev, lambda r, t=term: _per_step(r, f"eval/episode_reward/{t}", "eval/avg_episode_length"))
  add("eval length", ev, lambda r: r.get("eval/avg_episode_length"))
  add("train length", tr, lambda r: r.get("episode/length"))
  add("learning rate", tr, lambda r: r.get("episode/learning_rate"))
  add("kl", tr, lambda r: r.get("episode/kl_mean"))
  return out


def plot(run_dir, path=None) -> pathlib.Path:
  """The curves of `run_dir` as a PNG (default RUN/curves.png); returns its path."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  from tars3d_mjx.io import atomic_save_figure

  run_dir = pathlib.Path(run_dir)
  rows = read_rows(run_dir)
  s = series(rows)
  if not s:
    raise ValueError(f"{run_dir / rundir.METRICS_FILE} has no evaluation or training rows to plot")
  path = pathlib.Path(path) if path else run_dir / "curves.png"
  fig, axes = plt.subplots(2, 3, figsize=(13, 6.4))
  groups = [
    ["eval speed", "train speed"],
    ["eval reward", "train reward"],
    [f"term {t}" for t in rewards.TERM_NAMES + rewards.MODE_TERM_NAMES],
    ["eval length", "train length"],
    ["learning rate"],
    ["kl"],
  ]
  for ax, title, names in zip(axes.flat, PANELS, groups):
    drawn = [n for n in names if n in s]
    for name in drawn:
      steps, values = s[name]
      ax.plot(steps, values, marker="." if len(steps) < 30 else None, label=name.removeprefix("term "))
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("env steps")
    if title in LOG_SCALE and drawn and min(s[drawn[0]][1]) > 0:
      ax.set_yscale("log")
    if len(drawn) > 1:
      ax.legend(fontsize=7)
    if not drawn:
      ax.text(0.5, 0.5, "not logged", ha="center", va="center", transform=ax.transAxes)
  fig.suptitle(f"{run_dir.name}: {len(rows)} metrics rows", fontsize=10)
  fig.tight_layout()
  atomic_save_figure(fig, path)
  return path
