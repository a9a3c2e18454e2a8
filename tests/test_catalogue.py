"""benchmarks/catalogue.py: its points are valid sweep points, and docs/gaits.md states what emerged.

The page is built from sweep folders written here by hand (a plan and each point's result.json,
as `tars3d sweep` leaves them), so no training runs."""

import json
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
import catalogue  # noqa: E402

from tars3d_mjx import sweep  # noqa: E402


def _result(name, env, seed, gait, speed, cot, gaits=None):
  return {
    "name": name,
    "env": env,
    "seed": seed,
    "gait": gait,
    "gaits": gaits or {gait: 8},
    "forward_speed_m_s": speed,
    "fall_rate": 0.0,
    "cost_of_transport": cot,
    "heading_drift_deg": 5.0,
    "axle_turns": 1.0,
  }


def _write_sweep(folder, task, found):
  """A sweep folder of `task`'s catalogue points; `found`: {point index: (gait, speed, cot)}."""
  plan = sweep.plan(task, catalogue.points(task), 1, {"num_timesteps": 1000}, "tiny")
  plan = json.loads(json.dumps(plan))  # as read back from sweep.json (tuples are lists)
  (folder / task).mkdir(parents=True)
  (folder / task / sweep.PLAN_FILE).write_text(json.dumps(plan))
  for i, (gait, speed, cot) in found.items():
    p = plan["points"][i]
    (folder / task / "points" / p["name"]).mkdir(parents=True)
    row = _result(p["name"], p["env"], p["seed"], gait, speed, cot)
    (folder / task / "points" / p["name"] / sweep.RESULT_FILE).write_text(json.dumps(row))


def test_points_are_valid_sweep_points_and_cover_every_behaviour():
  for task in catalogue.TASKS:
    plan = sweep.plan(task, catalogue.points(task), 1, {}, "tiny")  # validates every override
    assert len({p["name"] for p in plan["points"]}) == len(plan["points"])
  roll = catalogue.points("roll")
  base = catalogue.BASE
  assert base in roll and all(
    {**base, "reward.scales.energy": w} in roll for w in catalogue.ENERGY_WEIGHTS if w != -0.05
  )
  assert (
    sum(len(catalogue.points(t)) for t in catalogue.TASKS)
    == len(catalogue.BEHAVIOURS) + len(catalogue.ENERGY_WEIGHTS) - 1
  )
  # Without the priors no hip is locked: the point's command line carries the empty tuple.
  hop = next(b for b in catalogue.BEHAVIOURS if b.expected == "hop")
  cmd = sweep._train_command("roll", pathlib.Path("x"), {"env": hop.env, "seed": 0}, "tiny", {})
  assert "task.locked_hips=()" in cmd
  with pytest.raises(ValueError, match="'terrain': the catalogue has walk, roll"):
    catalogue.points("terrain")


def test_front_keeps_only_the_rolls_no_other_is_faster_and_cheaper():
  rows = [
    {"gait": "roll", "forward_speed_m_s": 0.5, "cost_of_transport": 0.3},
    {"gait": "roll", "forward_speed_m_s": 0.4, "cost_of_transport": 0.35},  # dominated
    {"gait": "roll", "forward_speed_m_s": 0.7, "cost_of_transport": 0.5},
    {"gait": "hop", "forward_speed_m_s": 0.9, "cost_of_transport": 0.1},  # not a roll
    {"gait": "roll", "forward_speed_m_s": 0.2, "cost_of_transport": 0.2},
  ]
  assert [r["forward_speed_m_s"] for r in catalogue.front(rows)] == [0.2, 0.5, 0.7]


def test_the_front_summary_names_the_rolls_that_meet_the_paper_or_the_cheapest():
  row = lambda w, v, c, gait="roll": {"energy_weight": w, "gait": gait, "forward_speed_m_s": v, "cost_of_transport": c}
  short = [row(-0.05, 0.70, 0.46), row(-2.0, 0.675, 0.28), row(-5.0, 0.9, 0.1, "hop")]
  text = catalogue.front_summary(short)
  assert text.startswith("No roll meets the paper's aim. The cheapest, at energy weight -2.0, rolls at 0.675 m/s")
  assert "CoT 0.28, 1.6x the paper's 0.18" in text and "CoT goes from 0.46 to 0.28" in text
  text = catalogue.front_summary(short + [row(-3.0, 0.52, 0.17), row(-4.0, 0.6, 0.18)])
  assert text.startswith("2 of 4 rolls meet the paper's aim; the fastest of them rolls at 0.600 m/s with CoT 0.18")
  assert catalogue.front_summary([row(-1.0, 0.1, 0.5, "rock")]) == "No point of the energy sweep rolled."


def test_the_page_says_what_emerged_and_what_was_not_measured(tmp_path):
  empty = catalogue.markdown(tmp_path / "none", None, None)
  # One row per behaviour and one for the energy front.
  assert "**Not measured yet**" in empty and empty.count("| not measured |") == len(catalogue.BEHAVIOURS) + 1
  # Walk: the walk emerged, the misaligned heading gave a walk (not the asymmetric gait), the
  # slow point is missing. Roll: the roll, and two energy points, one meeting the paper's aim.
  _write_sweep(tmp_path, "walk", {0: ("walk", 0.35, 1.2), 1: ("walk", 0.3, 1.3)})
  roll_points = catalogue.points("roll")
  i_energy = roll_points.index({**catalogue.BASE, "reward.scales.energy": -0.5})
  _write_sweep(tmp_path, "roll", {0: ("roll", 0.72, 0.37), i_energy: ("roll", 0.55, 0.17)})
  page = catalogue.markdown(tmp_path, "NVIDIA H100 80GB HBM3", "2026-12-18")
  assert "Card: NVIDIA H100 80GB HBM3. Date: 2026-12-18." in page and "Not measured yet" not in page
  rows = {line.split(" | ")[0].lstrip("| "): line for line in page.splitlines() if line.startswith("| ")}
  assert "| walk 8 | yes |" in rows["walk"]
  assert "| asymmetric | walk 8 | no |" in rows["misaligned heading"]
  assert "not measured" in rows["low target speed"] and "not measured" in rows["no priors, spin dominant"]
  assert "`task.locked_hips=()`" in rows["no priors, heading dominant"]
  assert "| -0.5 | roll | 0.550 m/s | 0% | 0.17 | yes | yes | 0 |" in page
  assert "| -0.05 | roll | 0.720 m/s | 0% | 0.37 | yes | no | 0 |" in page
  assert catalogue.plot_front(tmp_path, tmp_path / "front.png")
  assert (tmp_path / "front.png").read_bytes()[:4] == b"\x89PNG"
  assert not catalogue.plot_front(tmp_path / "none", tmp_path / "none.png")


def test_a_shipped_policy_runs_in_jax_as_the_runtime_runs_it_and_its_label_makes_a_row(tmp_path):
  import jax
  import numpy as np

  import tars3d_mjx
  from tars3d_mjx import evaluate
  from tars3d_mjx.runtime.policy import Policy

  path = pathlib.Path(__file__).resolve().parents[1] / "policies" / "roll.npz"
  env = tars3d_mjx.make_env("roll")
  policy = evaluate.exported_policy(path, env)
  obs = np.random.default_rng(0).normal(size=(5, env.observation_size)).astype(np.float32)
  got = np.asarray(jax.jit(lambda p, o: policy.bind(p)(o))(policy.params, obs))
  np.testing.assert_allclose(got, Policy.load(path).action(obs), atol=1e-5)
  row = {
    "policy": "policies/roll.npz",
    "task": "roll",
    "card": "NVIDIA H200",
    "date": "2026-12-16",
    **_result("roll", {}, 0, "roll", 0.7, 0.37, gaits={"roll": 60, "fallen": 4}),
    "episodes": 64,
    "seconds": 10.0,
  }
  (tmp_path / "shipped").mkdir()
  (tmp_path / "shipped" / "roll.json").write_text(json.dumps(row))
  page = catalogue.markdown(tmp_path, None, None)
  assert "| `policies/roll.npz` | roll | NVIDIA H200, 2026-12-16 | roll 60, fallen 4 | — | 0.700 m/s |" in page


def test_the_committed_page_shows_the_committed_labels():
  root = pathlib.Path(__file__).resolve().parents[1]
  page = (root / "docs" / "gaits.md").read_text()
  rows = catalogue._shipped_section(root / "benchmarks" / "results" / "catalogue")
  assert rows and all(line in page for line in rows)
  assert "policies/walk.npz" in page and "policies/roll.npz" in page


def test_points_a_time_limit_stopped_are_labelled_from_their_checkpoint_or_shown_as_stopped(tmp_path, monkeypatch):
  from tars3d_mjx import rundir

  committed = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "catalogue" / "roll" / "points"
  config = next(committed.glob("*/config.json")).read_text()  # a full-config roll point: 20.07M steps planned
  _write_sweep(tmp_path, "roll", {0: ("roll", 0.72, 0.37)})
  plan = json.loads((tmp_path / "roll" / sweep.PLAN_FILE).read_text())
  i_energy = catalogue.points("roll").index({**catalogue.BASE, "reward.scales.energy": -0.5})
  stopped, unsaved = (tmp_path / "roll" / "points" / plan["points"][i]["name"] for i in (i_energy, i_energy + 1))
  for run_dir in (stopped, unsaved):
    run_dir.mkdir(parents=True)
    (run_dir / rundir.CONFIG_FILE).write_text(config)
    evals = [{"step": 0, "eval/episode_forward_speed": 0.0}, {"step": 12_042_240, "eval/episode_forward_speed": 612.0}]
    (run_dir / "metrics.jsonl").write_text(
      "\n".join(json.dumps(dict(e, **{"eval/avg_episode_length": 1000.0})) for e in evals)
    )
  checkpoint = stopped / rundir.CHECKPOINT_DIR / "000012042240"
  checkpoint.mkdir(parents=True)
  (checkpoint / rundir.COMPLETE_MARKER).write_text("")
  # Before labelling, both show how far they got and Brax's last evaluation, and nothing else.
  page = catalogue.markdown(tmp_path, None, None)
  line = "not labelled: seed 0 stopped at 12.0M of 20.1M steps, Brax's last evaluation 0.612 m/s"
  assert page.count(line) == 2
  evaluated = []

  def fake_evaluate(run_dir, episodes, seconds, seed=0):
    evaluated.append((pathlib.Path(run_dir), episodes, seconds, seed))
    metrics = {k: v for k, v in _result("", {}, 0, "roll", 0.6, 0.2).items() if k not in ("name", "env", "seed")}
    return {"step": 12_042_240, **metrics}  # as sweep.evaluate_point returns: the metrics, not the point

  monkeypatch.setattr(sweep, "evaluate_point", fake_evaluate)
  written = catalogue.label_stopped(tmp_path, episodes=3, seconds=2.0)
  # Only the stopped point with a checkpoint: not the finished one, not the one without a checkpoint.
  assert written == [stopped / catalogue.PARTIAL_FILE] and evaluated == [(stopped, 3, 2.0, 1000)]
  row = json.loads(written[0].read_text())
  assert row["name"] == plan["points"][i_energy]["name"] and row["planned_steps"] == 20_070_400
  page = catalogue.markdown(tmp_path, None, None)
  assert "| -0.5 | roll | 0.600 m/s | 0% | 0.20 | yes | no | 0 (at 12.0M of 20.1M steps) |" in page
  assert page.count(line) == 1  # the point without a checkpoint is still only shown as stopped
  # A finished run of the point (`run` trains it on) takes the place of the partial label.
  (stopped / sweep.RESULT_FILE).write_text(json.dumps(_result(row["name"], row["env"], 0, "roll", 0.65, 0.25)))
  assert "| -0.5 | roll | 0.650 m/s | 0% | 0.25 | yes | no | 0 |" in catalogue.markdown(tmp_path, None, None)
  assert catalogue.label_stopped(tmp_path) == []


def test_each_sweep_names_the_machine_it_ran_on(tmp_path):
  _write_sweep(tmp_path, "walk", {0: ("walk", 0.35, 1.2)})
  (tmp_path / "walk" / catalogue.MACHINE_FILE).write_text(
    json.dumps({"card": "NVIDIA H200", "date": "2026-12-21", "command": "STAGES=catalogue", "note": "alone"})
  )
  page = catalogue.markdown(tmp_path, "NVIDIA H100 80GB HBM3", "2026-12-18")
  assert "Walk sweep: card NVIDIA H200, date 2026-12-21, `STAGES=catalogue`; alone." in page
  # A sweep without its own record takes the card and date given to `docs`.
  assert "Roll sweep: card NVIDIA H100 80GB HBM3, date 2026-12-18." in page
  assert "Card: NVIDIA H100 80GB HBM3. Date: 2026-12-18." not in page
