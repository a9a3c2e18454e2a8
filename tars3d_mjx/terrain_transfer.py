"""`tars3d terrain-transfer`: policies on rough ground of growing amplitude, beside the paper's Table I.

Each run's latest checkpoint is evaluated (`evaluate.rollout_metrics`: deterministic episodes from
the env's reset noise on fixed seeds, an episode ending at its first fall) in its own task on the
heightfield (`scene=terrain`) at each amplitude: +-0 is the level heightfield, so every row stands
on the same contact model. A run trained on the plane meets the heightfield here for the first
time. Success is an episode that does not fall in `seconds`.

The paper (Sec. V-B, Table I) transfers its flat-ground roll policy to Isaac's random terrain:
stable rolling at +-1.0 cm, about 25 % success at +-1.25-1.5 cm, failure beyond. It prints
+-1.0 cm as ~0.16 l0; with its own leg length (l = 0.124 m, `constants.PAPER_LEG_LENGTH_M`)
1.0 cm is 0.081 l0, so the `/ l0` column is computed from that length and differs from the
paper's by a factor of about 2.
"""

from __future__ import annotations

import math

import numpy as np

from tars3d_mjx import constants as c

AMPLITUDES_M = (0.0, 0.005, 0.010, 0.0125, 0.015, 0.020)


def paper_outcome(amplitude_m: float) -> str:
  """The paper's Table I at `amplitude_m` ("-" where it reports nothing)."""
  cm = round(amplitude_m * 100, 4)
  if cm == 1.0:
    return "stable rolling"
  if 1.25 <= cm <= 1.5:
    return "~25 %"
  if cm > 1.5:
    return "failure"
  return "-"


def check_amplitudes(amplitudes) -> list[float]:
  out = []
  for a in amplitudes:
    if not (isinstance(a, (int, float)) and math.isfinite(a) and 0.0 <= a <= 0.05):
      raise ValueError(f"terrain amplitude {a!r} m is not in [0, 0.05] m (e.g. 0.01 for +-1 cm)")
    out.append(float(a))
  if not out:
    raise ValueError(f"no amplitudes given; the paper's table uses {', '.join(map(str, AMPLITUDES_M))} m")
  return out


def transfer_table(
  run_dirs, amplitudes=AMPLITUDES_M, episodes: int = 256, seconds: float = 10.0, seed: int = 0, progress: bool = True
) -> dict:
  """{"rows": [one per run and amplitude], ...}: success rate, forward speed and heading drift."""
  from tqdm.auto import tqdm

  from tars3d_mjx import evaluate, rundir

  amplitudes = check_amplitudes(amplitudes)
  if episodes < 1:
    raise ValueError(f"episodes must be >= 1, got {episodes}")
  rows = []
  bar = tqdm(total=len(run_dirs) * len(amplitudes), desc="terrain transfer", disable=not progress)
  for run_dir in run_dirs:
    run = rundir.read_run_config(run_dir)
    step = None  # the latest checkpoint, then that one at every amplitude
    for amplitude in amplitudes:
      bar.set_postfix_str(f"{run_dir} +-{amplitude * 100:g} cm")
      env, policy, step = evaluate.load_policy(run_dir, step, {"scene": "terrain", "terrain.amplitude_m": amplitude})
      m = evaluate.rollout_metrics(env, policy, episodes, seconds, seed)
      rows.append(
        {
          "run": str(run_dir),
          "task": run["task"],
          "trained_on": run["env_config"].get("scene", "flat"),
          "step": step,
          "amplitude_m": amplitude,
          "amplitude_over_l0": amplitude / c.PAPER_LEG_LENGTH_M,
          "episodes": episodes,
          "success_rate": m["success_rate"],
          "forward_speed_m_s": m["forward_speed_m_s"],
          "heading_drift_deg": m["heading_drift_deg"],
          "axle_turns": m.get("axle_turns"),
          "paper": paper_outcome(amplitude),
        }
      )
      bar.update()
  bar.close()
  return {"episodes": episodes, "seconds": seconds, "seed": seed, "amplitudes_m": amplitudes, "rows": rows}


def markdown(table: dict) -> str:
  lines = [
    "| run | trained on | amplitude | / l0 | success | forward speed | heading drift | paper (Table I) |",
    "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |",
  ]
  for r in table["rows"]:
    lines.append(
      f"| `{r['run']}` ({r['task']}) | {r['trained_on']} | +-{r['amplitude_m'] * 100:g} cm | "
      f"{r['amplitude_over_l0']:.3f} | {r['success_rate']:.0%} | {r['forward_speed_m_s']:.3f} m/s | "
      f"{r['heading_drift_deg']:.1f} deg | {r['paper']} |"
    )
  return "\n".join(lines) + "\n"


def plot(table: dict, path) -> None:
  """Success rate and forward speed against amplitude, one line per run, the paper's bands shaded."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  from tars3d_mjx.io import atomic_save_figure

  fig, (ax_s, ax_v) = plt.subplots(1, 2, figsize=(10, 3.6))
  runs = dict.fromkeys(r["run"] for r in table["rows"])
  for run in runs:
    rows = sorted((r for r in table["rows"] if r["run"] == run), key=lambda r: r["amplitude_m"])
    cm = np.array([r["amplitude_m"] * 100 for r in rows])
    label = f"{run} ({rows[0]['task']}, trained on {rows[0]['trained_on']})"
    ax_s.plot(cm, [100 * r["success_rate"] for r in rows], "o-", label=label)
    ax_v.plot(cm, [r["forward_speed_m_s"] for r in rows], "o-", label=label)
  # The paper's Table I: stable at 1.0 cm, ~25 % at 1.25-1.5 cm, failure beyond.
  ax_s.plot([1.0], [100], "k*", ms=10, label="paper: stable rolling")
  ax_s.plot([1.25, 1.5], [25, 25], "k-", lw=3, label="paper: ~25 %")
  ax_s.axvspan(1.5, max(2.0, ax_s.get_xlim()[1]), color="0.9", zorder=0, label="paper: failure")
  ax_s.set(xlabel="terrain amplitude +- cm", ylabel="episodes without a fall %", ylim=(-5, 105))
  ax_v.set(xlabel="terrain amplitude +- cm", ylabel="forward speed m/s")
  ax_s.legend(fontsize=7)
  fig.tight_layout()
  atomic_save_figure(fig, path)
