"""The paper's behaviour catalogue (Sec. IV-B, V): the gaits PPO finds with and without the
structural priors, and a speed / cost-of-transport front of rolling policies, as `docs/gaits.md`.

Each behaviour is one `tars3d sweep` point: a task and the env settings that should bring it
out. The sweeps train every point (`--parallel` at once, sharing the card), evaluate it
deterministically and label its gait (`tars3d_mjx.gaits`); `docs` turns their results into the
page, stating for each behaviour whether the gait the paper reports is the one that emerged.

  python3 benchmarks/catalogue.py run --task walk --out catalogue --parallel 3 --timesteps 30000000
  python3 benchmarks/catalogue.py run --task roll --out catalogue --parallel 7 --timesteps 20000000
  python3 benchmarks/catalogue.py docs catalogue --card "NVIDIA H100 80GB HBM3" \
      --terrain benchmarks/results/terrain_transfer_h100.json -o docs/gaits.md

`run` resumes: run the same command again after an interruption (`tars3d sweep` semantics).
Points that a time limit stopped can be labelled from their last checkpoints first, on any
machine (`python3 benchmarks/catalogue.py label catalogue`); `run` still trains them to the end.
"""

from __future__ import annotations

import argparse
from collections import Counter
import dataclasses
import datetime
import json
import pathlib
import sys

# Every point trains on the nominal robot, as the paper's did: the behaviours come from the reward
# and the priors, not from domain randomization (which the full config turns on by default).
BASE = {"randomize.enabled": False}
# Without the priors: no hips locked and the robot starting from its stand, so rolling has to be
# found by the policy instead of being built into the pose (the paper's "without joint angle priors").
NO_PRIORS = {"task.locked_hips": (), "task.initial_hips_rad": (0.0, 0.0, 0.0)}


@dataclasses.dataclass(frozen=True)
class Behaviour:
  name: str
  task: str
  env: dict  # env overrides of the point (a `tars3d sweep` point)
  paper: str  # what the paper reports for this setting
  expected: str  # the gaits.LABELS label of that behaviour


BEHAVIOURS = (
  Behaviour(
    "walk", "walk", {}, "bipedal walk, the inner legs mostly hovering while the outer legs step (Fig. 5a)", "walk"
  ),
  Behaviour(
    "misaligned heading",
    "walk",
    {"task.heading_offset_deg": 45.0},
    "target heading misaligned with the start: an asymmetric gait, one side upright, the other oscillating (Fig. 5b)",
    "asymmetric",
  ),
  Behaviour(
    "low target speed",
    "walk",
    {"reward.target_speed_m_s": 0.1},
    "at low target speeds (< 0.5 m/s): diagonal pacing (Sec. V)",
    "pacing",
  ),
  Behaviour(
    "roll", "roll", {}, "rolling with the priors (outer hips at 90 deg): v ~ 0.51 m/s, CoT 0.18 (Fig. 5c)", "roll"
  ),
  Behaviour(
    "no priors, heading dominant",
    "roll",
    {**NO_PRIORS, "reward.scales.heading": 2.0, "reward.scales.spin": 0.02},
    "without joint priors, heading reward dominant: a frog-like hop twisting toward the goal (Fig. 5d)",
    "hop",
  ),
  Behaviour(
    "no priors, spin dominant",
    "roll",
    {**NO_PRIORS, "reward.scales.spin": 1.0, "reward.scales.heading": 0.1},
    "without joint priors, angular-velocity reward dominant: rocking in place, no forward progress (Fig. 5e)",
    "rock",
  ),
)
# The roll's energy weight for the speed / CoT front; the first, the env default, is the "roll" point.
ENERGY_WEIGHTS = (-0.05, -0.2, -0.5, -1.0, -2.0)
PAPER_ROLL = {"forward_speed_m_s": 0.51, "cost_of_transport": 0.18}
TASKS = ("walk", "roll")
# A point's label from the checkpoint a time limit left (`label`), beside sweep.RESULT_FILE.
PARTIAL_FILE = "result_partial.json"


def points(task: str) -> list[dict]:
  """The sweep points of `task`: its behaviours, then (roll) the energy weights not yet among them."""
  if task not in TASKS:
    raise ValueError(f"task {task!r}: the catalogue has {', '.join(TASKS)}")
  out = [{**BASE, **b.env} for b in BEHAVIOURS if b.task == task]
  if task == "roll":
    out += [{**BASE, **_energy_env(w)} for w in ENERGY_WEIGHTS[1:]]
  return out


def _energy_env(weight: float) -> dict:
  """The env overrides of the energy point `weight` (none at the default: the "roll" behaviour)."""
  return {} if weight == ENERGY_WEIGHTS[0] else {"reward.scales.energy": weight}


def _energy_rows(plan: dict | None, results: dict) -> list[dict]:
  """The results of the energy points, each with its `energy_weight`, in ENERGY_WEIGHTS order."""
  return [{**r, "energy_weight": w} for w in ENERGY_WEIGHTS for r in _rows_for(plan, results, _energy_env(w))]


def load_sweep(folder: pathlib.Path) -> tuple[dict | None, dict]:
  """(the sweep's plan or None, {point name: result}) of one task's sweep folder."""
  from tars3d_mjx import sweep

  plan_path = folder / sweep.PLAN_FILE
  if not plan_path.is_file():
    return None, {}
  plan = json.loads(plan_path.read_text())
  results = {}
  for p in plan["points"]:
    point = folder / "points" / p["name"]
    if (point / sweep.RESULT_FILE).is_file():
      results[p["name"]] = json.loads((point / sweep.RESULT_FILE).read_text())
    elif (point / PARTIAL_FILE).is_file():
      results[p["name"]] = {**json.loads((point / PARTIAL_FILE).read_text()), "partial": True}
  return plan, results


def stopped_points(folder: pathlib.Path, plan: dict | None, results: dict, env: dict) -> list[dict]:
  """The points with settings `env` whose training stopped before their last epoch and that hold
  no label: how far each got and Brax's last evaluation speed (from its metrics.jsonl)."""
  from tars3d_mjx import sweep

  out = []
  for p in _points_for(plan, env):
    run_dir = folder / "points" / p["name"]
    if p["name"] in results or not (run_dir / "metrics.jsonl").is_file():
      continue
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line.strip()]
    evals = [r for r in rows if "eval/episode_forward_speed" in r]
    if evals:
      last = evals[-1]
      speed = last["eval/episode_forward_speed"] / max(last.get("eval/avg_episode_length", 1.0), 1.0)
      out.append(
        {"seed": p["seed"], "step": last["step"], "planned_steps": sweep.planned_steps(run_dir), "speed": speed}
      )
  return out


def _stopped_cell(stopped: list[dict]) -> str:
  return "; ".join(
    f"not labelled: seed {r['seed']} stopped at {r['step'] / 1e6:.1f}M of {r['planned_steps'] / 1e6:.1f}M steps, "
    f"Brax's last evaluation {r['speed']:.3f} m/s"
    for r in stopped
  )


def _seed_cell(r: dict) -> str:
  """A result's seed, with how far its training got when a time limit stopped it (a partial label)."""
  if not r.get("partial") or r["step"] >= r["planned_steps"]:
    return str(r["seed"])
  return f"{r['seed']} (at {r['step'] / 1e6:.1f}M of {r['planned_steps'] / 1e6:.1f}M steps)"


def label_stopped(folder, episodes: int = 64, seconds: float = 10.0) -> list[pathlib.Path]:
  """Label every catalogue point whose training a time limit stopped (a checkpoint, no result)
  from its latest checkpoint, as `run` would label a finished one: `<point>/result_partial.json`,
  with the steps reached and planned. `run` still trains such a point to its end."""
  from tars3d_mjx import sweep
  from tars3d_mjx.io import atomic_write_text

  written = []
  for task in TASKS:
    plan, _ = load_sweep(pathlib.Path(folder) / task)
    for p in plan["points"] if plan else []:
      run_dir = pathlib.Path(folder) / task / "points" / p["name"]
      if (run_dir / sweep.RESULT_FILE).is_file() or not sweep._resumable(run_dir):
        continue
      metrics = sweep.evaluate_point(run_dir, episodes, seconds, seed=1000 + p["seed"])
      row = {**p, "run": str(run_dir), "planned_steps": sweep.planned_steps(run_dir), **metrics}
      atomic_write_text(run_dir / PARTIAL_FILE, json.dumps(row, indent=2))
      written.append(run_dir / PARTIAL_FILE)
  return written


def _points_for(plan: dict | None, env: dict) -> list[dict]:
  """The plan's points (every seed) with settings `env` (compared as JSON: tuples are lists there)."""
  if plan is None:
    return []
  want = json.loads(json.dumps({**BASE, **env}))
  return [p for p in plan["points"] if p["env"] == want]


def _rows_for(plan: dict | None, results: dict, env: dict) -> list[dict]:
  """The results of every seed of the point with settings `env`."""
  return [results[p["name"]] for p in _points_for(plan, env) if p["name"] in results]


def front(rows: list[dict]) -> list[dict]:
  """The non-dominated rolls (faster, or cheaper): sorted by CoT, each faster than every cheaper one."""
  rolls = sorted(
    (r for r in rows if r.get("gait") == "roll" and r.get("cost_of_transport") is not None),
    key=lambda r: (r["cost_of_transport"], -r["forward_speed_m_s"]),
  )
  out, best = [], -float("inf")
  for r in rolls:
    if r["forward_speed_m_s"] > best:
      out.append(r)
      best = r["forward_speed_m_s"]
  return out


def front_summary(energy: list[dict]) -> str:
  """One sentence on the energy sweep's rolls against the paper's: which meet its aim, else the
  cheapest roll and how far the heaviest energy weight moved the cost from the lightest's."""
  rolls = [r for r in energy if r.get("gait") == "roll" and r.get("cost_of_transport") is not None]
  if not rolls:
    return "No point of the energy sweep rolled."
  speed, cot = PAPER_ROLL["forward_speed_m_s"], PAPER_ROLL["cost_of_transport"]
  meets = [r for r in rolls if r["forward_speed_m_s"] >= speed and r["cost_of_transport"] <= cot]
  if meets:
    best = max(meets, key=lambda r: r["forward_speed_m_s"])
    return (
      f"{len(meets)} of {len(rolls)} rolls meet the paper's aim; the fastest of them rolls at "
      f"{best['forward_speed_m_s']:.3f} m/s with CoT {best['cost_of_transport']:.2f} (energy weight {best['energy_weight']})."
    )
  cheapest = min(rolls, key=lambda r: r["cost_of_transport"])
  light, heavy = (max(rolls, key=lambda r: r["energy_weight"]), min(rolls, key=lambda r: r["energy_weight"]))
  return (
    f"No roll meets the paper's aim. The cheapest, at energy weight {cheapest['energy_weight']}, rolls at "
    f"{cheapest['forward_speed_m_s']:.3f} m/s with CoT {cheapest['cost_of_transport']:.2f}, "
    f"{cheapest['cost_of_transport'] / cot:.1f}x the paper's {cot}; from weight {light['energy_weight']} to "
    f"{heavy['energy_weight']} the CoT goes from {light['cost_of_transport']:.2f} to {heavy['cost_of_transport']:.2f} "
    f"and the speed from {light['forward_speed_m_s']:.3f} to {heavy['forward_speed_m_s']:.3f} m/s."
  )


def _fmt(v, spec=".3f"):
  return "—" if v is None else format(v, spec)


def _settings(env: dict) -> str:
  from tars3d_mjx.sweep import cli_value

  if not env:
    return "the task's defaults"
  return " ".join(f"`{k}={cli_value(v)}`" for k, v in env.items())


# Env steps per point of the GPU campaign (`STAGES=catalogue`): enough for the full config to roll
# well past 0.5 m/s (20M) and to walk (30M) on one card shared by every point.
CAMPAIGN_STEPS = {"walk": 30_000_000, "roll": 20_000_000}
# Envs per point with the full config: every point of docs/gaits.md trained with 2048 (the walk's
# default; the roll's full default is 8192, which learns less per env step than 20M steps need).
CATALOGUE_ENVS = 2048


def _sweep_command(task: str, folder: str, plan: dict | None) -> str:
  steps = CAMPAIGN_STEPS[task] if plan is None else plan.get("ppo", {}).get("num_timesteps")
  extra = f" --parallel {len(points(task))}" + (f" --timesteps {steps}" if steps else "")
  return f"python3 benchmarks/catalogue.py run --task {task} --out {folder}{extra}"


def label_shipped(policy_path, folder, episodes: int = 64, seconds: float = 10.0, seed: int = 0) -> pathlib.Path:
  """A shipped policy's gait: its .npz run in the nominal env of its task, `episodes`
  deterministic episodes labelled by `gaits.classify`; with its model card's training facts, as
  `<folder>/shipped/<name>.json`."""
  import tars3d_mjx
  from tars3d_mjx import evaluate, sweep
  from tars3d_mjx.io import atomic_write_text

  policy_path = pathlib.Path(policy_path)
  card_path = policy_path.with_suffix(".json")
  if not card_path.is_file():
    raise SystemExit(f"catalogue shipped: {policy_path} has no model card JSON {card_path}")
  card = json.loads(card_path.read_text())
  env = tars3d_mjx.make_env(card["task"])
  row = {
    "policy": str(policy_path),
    "task": card["task"],
    "card": card.get("card"),
    "date": card.get("date"),
    "command": card.get("command"),
    "seed": seed,
    **sweep.gait_metrics(env, evaluate.exported_policy(policy_path, env), episodes, seconds, seed),
  }
  out = pathlib.Path(folder) / "shipped" / f"{policy_path.stem}.json"
  out.parent.mkdir(parents=True, exist_ok=True)
  atomic_write_text(out, json.dumps(row, indent=2))
  return out


def _counts(counts: dict) -> str:
  """{'walk': 63, 'pacing': 1} -> 'walk 63, pacing 1' (most frequent first)."""
  return ", ".join(f"{k} {v}" for k, v in Counter(counts).most_common())


def _shipped_section(folder: pathlib.Path) -> list[str]:
  rows = [json.loads(p.read_text()) for p in sorted((folder / "shipped").glob("*.json"))]
  if not rows:
    return []
  lines = [
    "## The shipped policies, labelled",
    "",
    "The pretrained GPU policies of `policies/` (trained with the commands of their model cards), run in the nominal "
    "env of their task and labelled the same way (`python3 benchmarks/catalogue.py shipped policies/NAME.npz`).",
    "",
    "| policy | task | trained on | found (episodes per label) | supports, hovering legs (episodes) | forward speed | falls | CoT (mech.) | heading drift | turns about the axle | episodes |",
    "| --- | --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
  ]
  for r in rows:
    found = _counts(r["gaits"])
    legs = "; ".join(x for x in (_counts(r.get("supports", {})), _counts(r.get("hovering", {}))) if x) or "—"
    lines.append(
      f"| `{r['policy']}` | {r['task']} | {r['card']}, {r['date']} | {found} | {legs} | {r['forward_speed_m_s']:.3f} m/s | "
      f"{r['fall_rate']:.0%} | {_fmt(r['cost_of_transport'], '.2f')} | {r['heading_drift_deg']:.1f}° | "
      f"{r['axle_turns']:.2f} | {r['episodes']} × {r['seconds']:g} s |"
    )
  return lines + [""]


MACHINE_FILE = "machine.json"


def _machine(sweep_folder: pathlib.Path) -> dict | None:
  """A sweep's `machine.json` (card, date, command, note: written where it ran), or None."""
  path = sweep_folder / MACHINE_FILE
  return json.loads(path.read_text()) if path.is_file() else None


def markdown(
  folder,
  card: str | None,
  date: str | None,
  terrain: dict | None = None,
  terrain_path: str | None = None,
  note: str | None = None,
) -> str:
  """docs/gaits.md from the catalogue's sweep folders (`<folder>/walk`, `<folder>/roll`), its
  labelled shipped policies (`<folder>/shipped`) and a terrain-transfer table (read from `terrain_path`)."""
  folder = pathlib.Path(folder)
  sweeps = {task: load_sweep(folder / task) for task in TASKS}
  measured = any(results for _, results in sweeps.values()) or any(
    next((folder / task / "points").glob("*/metrics.jsonl"), None) for task in TASKS
  )
  where = f"Card: {card or 'not recorded'}. Date: {date or 'not recorded'}."
  machines = {task: _machine(folder / task) for task in TASKS}
  if any(machines.values()):  # each sweep's own record, the arguments standing in where one has none
    where = " ".join(
      f"{task.capitalize()} sweep: card {m.get('card') or card or 'not recorded'}, "
      f"date {m.get('date') or date or 'not recorded'}"
      + (f", `{m['command']}`" if m.get("command") else "")
      + (f"; {m['note']}" if m.get("note") else "")
      + "."
      for task, m in ((t, machines[t] or {}) for t in TASKS)
    )
  lines = [
    "# The behaviour catalogue",
    "",
    "The gaits PPO finds on TARS3D with and without the paper's structural priors (Sec. IV-B and V of the paper),",
    "each a `tars3d sweep` point trained on the GPU, evaluated deterministically and labelled by",
    "`tars3d_mjx.gaits.classify` (speed, falls, CoT from actuator power, heading drift, turns about the axle).",
    "Every point trains on the nominal robot (`randomize.enabled=false`): the behaviours come from the reward and the priors.",
    "Generated by `python3 benchmarks/catalogue.py docs` from the sweeps' `result.json` files. A point whose",
    "training a time limit stopped is labelled from its last checkpoint by `catalogue.py label` (its seed cell",
    "says how far it got), or, without a checkpoint, shows how far it got and Brax's last evaluation.",
    "",
  ]
  if not measured:
    lines += [
      "**Not measured yet**: no catalogue sweep has run on a GPU. The commands below produce every row.",
      "",
    ]
  else:
    lines += [where + (f" {note}" if note else ""), ""]
  lines += [
    "## Behaviours",
    "",
    "| behaviour | task | settings | paper | expected | found (episodes per label) | emerged | forward speed | falls | CoT (mech.) | heading drift | seeds |",
    "| --- | --- | --- | --- | --- | --- | --- | ---: | ---: | ---: | ---: | --- |",
  ]
  for b in BEHAVIOURS:
    plan, results = sweeps[b.task]
    rows = _rows_for(plan, results, b.env)
    if not rows:
      found = _stopped_cell(stopped_points(folder / b.task, plan, results, b.env)) or "not measured"
      lines.append(
        f"| {b.name} | {b.task} | {_settings(b.env)} | {b.paper} | {b.expected} | {found} | — | — | — | — | — | — |"
      )
      continue
    total = lambda key, rows=rows: sum((Counter(r.get(key, {})) for r in rows), Counter())
    labels = total("gaits")
    found = _counts(labels)
    for key in ("supports", "hovering"):
      if total(key):
        found += f"; {key} {_counts(total(key))}"
    emerged = "yes" if labels.most_common(1)[0][0] == b.expected else "no"
    mean = lambda key, rows=rows: sum(r[key] for r in rows) / len(rows)
    cots = [r["cost_of_transport"] for r in rows if r["cost_of_transport"] is not None]
    lines.append(
      f"| {b.name} | {b.task} | {_settings(b.env)} | {b.paper} | {b.expected} | {found} | {emerged} | "
      f"{mean('forward_speed_m_s'):.3f} m/s | {mean('fall_rate'):.0%} | {_fmt(sum(cots) / len(cots) if cots else None, '.2f')} | "
      f"{mean('heading_drift_deg'):.1f}° | {', '.join(_seed_cell(r) for r in rows)} |"
    )
  lines += ["", "Where a behaviour did not emerge, the row shows what did (the labels found, most frequent first).", ""]
  lines += _shipped_section(folder)

  energy = _energy_rows(*sweeps["roll"])
  lines += [
    "## Rolling: speed against cost of transport over the energy weight",
    "",
    f"The aim is a roll at ≥ {PAPER_ROLL['forward_speed_m_s']} m/s with CoT ≤ {PAPER_ROLL['cost_of_transport']} "
    "(the paper's learned roll). `reward.scales.energy` weights IsaacLab's energy cost (target × joint velocity).",
    "",
    "| energy weight | gait | forward speed | falls | CoT (mech.) | on the front | meets the paper | seed |",
    "| ---: | --- | ---: | ---: | ---: | --- | --- | --- |",
  ]
  on_front = {id(r) for r in front(energy)}
  for r in energy:
    meets = (
      r["gait"] == "roll"
      and r["cost_of_transport"] is not None
      and r["forward_speed_m_s"] >= PAPER_ROLL["forward_speed_m_s"]
      and r["cost_of_transport"] <= PAPER_ROLL["cost_of_transport"]
    )
    lines.append(
      f"| {r['energy_weight']} | {r['gait']} | {r['forward_speed_m_s']:.3f} m/s | {r['fall_rate']:.0%} | "
      f"{_fmt(r['cost_of_transport'], '.2f')} | {'yes' if id(r) in on_front else 'no'} | {'yes' if meets else 'no'} | {_seed_cell(r)} |"
    )
  stopped = [(w, r) for w in ENERGY_WEIGHTS for r in stopped_points(folder / "roll", *sweeps["roll"], _energy_env(w))]
  for w, r in stopped:
    lines.append(f"| {w} | {_stopped_cell([r])} | — | — | — | — | — | {r['seed']} |")
  if not energy and not stopped:
    lines.append("| " + ", ".join(map(str, ENERGY_WEIGHTS)) + " | not measured | — | — | — | — | — | — |")
  if energy:
    lines += ["", front_summary(energy), "", "![speed against CoT](gaits_front.png)"]
  lines += ["", "## Rough ground (the paper's Table I)", ""]
  if terrain:
    from tars3d_mjx import terrain_transfer

    lines += [
      f"Card: {terrain.get('card', 'not recorded')}. Date: {terrain.get('date', 'not recorded')}. "
      f"{terrain.get('episodes', '?')} episodes per amplitude. {terrain.get('about', '')}".rstrip(),
      "",
      terrain_transfer.markdown(terrain),
      "",
      f"```bash\n{terrain.get('command', 'tars3d terrain-transfer RUN...')}\n```",
    ]
    if not any(r.get("trained_on") != "flat" for r in terrain["rows"]):
      lines += [
        "",
        "A policy trained on rough ground, and this table from GPU policies: not measured yet "
        "(`STAGES=terrain bash benchmarks/gpu_campaign.sh`).",
      ]
  else:
    lines += ["Not measured on a GPU yet: `STAGES=terrain bash benchmarks/gpu_campaign.sh`."]
  lines += [
    "",
    "## Commands",
    "",
    "On one GPU, one sweep per call, its points sharing the card: `STAGES=catalogue CATALOGUE_TASKS=walk bash "
    "benchmarks/gpu_campaign.sh`, then `CATALOGUE_TASKS=roll`;",
    "the sweeps alone (`label` labels the points a time limit stopped, from their last checkpoints):",
    "",
    "```bash",
  ]
  for task in TASKS:
    lines.append(_sweep_command(task, str(folder), sweeps[task][0]))
  for path in sorted((folder / "shipped").glob("*.json")):
    lines.append(f"python3 benchmarks/catalogue.py shipped {json.loads(path.read_text())['policy']} --out {folder}")
  lines.append(f"python3 benchmarks/catalogue.py label {folder}")
  terrain_arg = f" --terrain {terrain_path}" if terrain_path else ""
  lines += [f"python3 benchmarks/catalogue.py docs {folder}{terrain_arg} -o docs/gaits.md", "```", ""]
  return "\n".join(lines)


def plot_front(folder, path) -> bool:
  """Speed against CoT of the energy sweep's points, the front joined, the paper's roll marked."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  from tars3d_mjx.io import atomic_save_figure

  rows = [r for r in _energy_rows(*load_sweep(pathlib.Path(folder) / "roll")) if r["cost_of_transport"] is not None]
  if not rows:
    return False
  fig, ax = plt.subplots(figsize=(6, 4))
  for gait in sorted({r["gait"] for r in rows}):
    mine = [r for r in rows if r["gait"] == gait]
    ax.scatter([r["cost_of_transport"] for r in mine], [r["forward_speed_m_s"] for r in mine], label=gait)
    for r in mine:
      ax.annotate(f"{r['energy_weight']}", (r["cost_of_transport"], r["forward_speed_m_s"]), fontsize=7)
  f = front(rows)
  if f:
    ax.plot([r["cost_of_transport"] for r in f], [r["forward_speed_m_s"] for r in f], "k--", lw=1, label="front")
  ax.scatter(
    [PAPER_ROLL["cost_of_transport"]], [PAPER_ROLL["forward_speed_m_s"]], marker="*", s=150, c="red", label="paper"
  )
  ax.set_xlabel("cost of transport (mechanical)")
  ax.set_ylabel("forward speed (m/s)")
  ax.set_title("roll over the energy weight (labels)")
  ax.legend(fontsize=8)
  fig.tight_layout()
  atomic_save_figure(fig, path)
  return True


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  sub = parser.add_subparsers(dest="cmd", required=True)
  p = sub.add_parser("run", help="train, evaluate and label one task's catalogue points (resumable)")
  p.add_argument("--task", choices=TASKS, required=True)
  p.add_argument("--out", required=True, help="the catalogue folder (the sweep goes to <out>/<task>)")
  p.add_argument("--parallel", type=int, default=1)
  p.add_argument("--timesteps", type=int, help="env steps per point (default: the config's)")
  p.add_argument(
    "--num-envs",
    type=int,
    help=f"envs per point (default: {CATALOGUE_ENVS} with the full config, the config's otherwise)",
  )
  p.add_argument("--size", choices=("auto", "full", "small", "tiny"), default="auto")
  p.add_argument("--seeds", type=int, default=1)
  p.add_argument("--episodes", type=int, default=64)
  p.add_argument("--seconds", type=float, default=10.0)
  p = sub.add_parser(
    "shipped", help="label a shipped policy (policies/NAME.npz) by its gait -> <folder>/shipped/NAME.json"
  )
  p.add_argument("policy", help="an exported .npz with its model card JSON beside it (policies/roll.npz)")
  p.add_argument("--out", required=True, help="the catalogue folder")
  p.add_argument("--episodes", type=int, default=64)
  p.add_argument("--seconds", type=float, default=10.0)
  p.add_argument("--seed", type=int, default=0)
  p = sub.add_parser(
    "label", help="label the points a time limit stopped, from their last checkpoints (-> result_partial.json)"
  )
  p.add_argument("folder", help="the catalogue folder")
  p.add_argument("--episodes", type=int, default=64)
  p.add_argument("--seconds", type=float, default=10.0)
  p = sub.add_parser("docs", help="docs/gaits.md (and its front plot) from a catalogue folder")
  p.add_argument("folder")
  p.add_argument("--card", help="the card the sweeps trained on")
  p.add_argument("--date", help="the date of the sweeps (default: today, UTC)")
  p.add_argument("--terrain", help="`tars3d terrain-transfer --json` of the GPU runs")
  p.add_argument("--note", help="a sentence on how the sweeps ran, printed beside the card")
  p.add_argument("-o", "--output", default="docs/gaits.md")
  args = parser.parse_args(argv)

  from tars3d_mjx.io import atomic_write_text

  if args.cmd == "run":
    import os

    import jax

    from tars3d_mjx import ppo_config, sweep

    if args.parallel > 1:  # before jax starts its backend below
      os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # as `tars3d sweep --parallel`
    ppo = {"num_timesteps": args.timesteps} if args.timesteps else {}
    size = ppo_config.default_size(jax.default_backend()) if args.size == "auto" else args.size
    num_envs = args.num_envs or (CATALOGUE_ENVS if size == "full" else None)
    if num_envs:
      ppo["num_envs"] = num_envs
    try:
      sweep.run_sweep(
        args.task,
        pathlib.Path(args.out) / args.task,
        points(args.task),
        seeds=args.seeds,
        ppo=ppo,
        size=None if args.size == "auto" else args.size,
        parallel=args.parallel,
        episodes=args.episodes,
        seconds=args.seconds,
      )
    except (ValueError, RuntimeError) as e:
      raise SystemExit(f"catalogue run: {e}") from None
    print((pathlib.Path(args.out) / args.task / "results.md").read_text())
    return 0
  if args.cmd == "shipped":
    out = label_shipped(args.policy, args.out, args.episodes, args.seconds, args.seed)
    print(f"wrote {out}")
    return 0
  if args.cmd == "label":
    written = label_stopped(args.folder, args.episodes, args.seconds)
    print("\n".join(f"wrote {p}" for p in written) or f"no stopped point with a checkpoint under {args.folder}")
    return 0
  terrain = json.loads(pathlib.Path(args.terrain).read_text()) if args.terrain else None
  date = args.date or datetime.datetime.now(datetime.timezone.utc).date().isoformat()
  out = pathlib.Path(args.output)
  text = markdown(args.folder, args.card, date, terrain, args.terrain, args.note)
  if plot_front(args.folder, out.parent / "gaits_front.png"):
    print(f"plot {out.parent / 'gaits_front.png'}")
  atomic_write_text(out, text)
  print(f"wrote {out}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
