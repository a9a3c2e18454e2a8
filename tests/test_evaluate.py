"""Evaluations of trained policies: one compiled program for every checkpoint of a network."""

import jax
import numpy as np
import pytest

from tars3d_mjx import evaluate, rundir
from tars3d_mjx.rollout import NetworkPolicy, jit_with_policy

CACHE_WRITE = "/jax/compilation_cache/cache_misses"  # JAX writes a newly compiled program


def test_checkpoints_of_one_network_share_their_evaluation_programs(tiny_roll_run):
  """The tiny run's first and last checkpoints hold different weights; evaluating the second
  after the first compiles nothing new (the weights are an argument of the programs, not
  constants folded into them), and gives the metrics of the second's own weights."""
  steps = rundir.checkpoint_steps(tiny_roll_run)
  (_, first, _), (_, last, _) = (evaluate.load_policy(tiny_roll_run, s) for s in (steps[0], steps[-1]))
  assert isinstance(first, NetworkPolicy) and isinstance(last, NetworkPolicy)
  leaves = [jax.tree_util.tree_leaves(p.params) for p in (first, last)]
  assert any(not np.array_equal(a, b) for a, b in zip(*leaves))

  writes, listening = [], [True]
  jax.monitoring.register_event_listener(lambda event, **_: listening[0] and event == CACHE_WRITE and writes.append(1))
  try:
    first_metrics = evaluate.evaluate(tiny_roll_run, episodes=2, seconds=0.3, step=steps[0])
    writes.clear()
    second = evaluate.evaluate(tiny_roll_run, episodes=2, seconds=0.3, step=steps[-1])
  finally:
    listening[0] = False  # JAX keeps its listeners for the process: this one goes idle
  assert writes == [], f"the second checkpoint's evaluation compiled {len(writes)} programs"
  assert second["step"] == steps[-1]

  # The program ran on the second's weights, not on constants of the first folded into it: the
  # same episodes (seed 0) move differently.
  moved = lambda m: (m["forward_speed_m_s"], m["heading_drift_deg"], m["cost_of_transport"])
  assert moved(second) != moved(first_metrics)


def test_jit_with_policy_passes_network_params_and_traces_controllers():
  network = NetworkPolicy(lambda params, obs: obs * params["gain"], {"gain": np.float32(2.0)})
  x = np.ones(3, np.float32)
  np.testing.assert_allclose(jit_with_policy(lambda pi, o: pi(o) + 1.0, network)(x), 3.0)
  np.testing.assert_allclose(jit_with_policy(lambda pi, o: pi(o) + 1.0, lambda o: -o)(x), 0.0)
  traced = jax.make_jaxpr(lambda p, o: network.bind(p)(o))(network.params, x)
  assert len(traced.jaxpr.invars) == 2  # the gain is an input of the program


def test_evaluate_names_the_complete_steps_and_runs_under_other_physics(tiny_roll_run, monkeypatch):
  """A step without a complete checkpoint is refused with the steps there are; a physics
  override evaluates the run's env with only the physics.* settings changed."""
  import mujoco

  with pytest.raises(ValueError, match=r"no complete checkpoint at step 170; complete steps: \[160, .*480\]"):
    evaluate.evaluate(tiny_roll_run, episodes=2, seconds=0.3, step=170)
  with pytest.raises(
    ValueError,
    match=r"physics.\* settings only, got reward.scales.alive; valid: physics.heightfield_collider, "
    r"physics.integrator, physics.max_contact_points, physics.solver_iterations",
  ):
    evaluate.evaluate(tiny_roll_run, physics={"reward.scales.alive": 1.0})
  metrics = evaluate.evaluate(tiny_roll_run, episodes=2, seconds=0.3, seed=1, step=480)
  assert metrics["step"] == 480 and metrics["seed"] == 1
  assert 0.0 <= metrics["fall_rate"] <= 1.0 and metrics["episode_length_s"] > 0 and metrics["axle_turns"] >= 0
  # Under other physics: the run's env with the physics overrides on top (the rollouts themselves
  # are the ones just run, so they are not compiled again here).
  seen = []
  monkeypatch.setattr(evaluate, "rollout_metrics", lambda env, *a: seen.append(env) or {"episodes": 2})
  other = {"physics.integrator": "implicitfast", "physics.solver_iterations": 2}
  metrics = evaluate.evaluate(tiny_roll_run, episodes=2, seconds=0.3, seed=1, step=480, physics=other)
  assert (seen[0].mj_model.opt.integrator, seen[0].mj_model.opt.iterations) == (
    mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    2,
  )
  assert (
    seen[0].config.reward.scales.alive
    == rundir.env_from_run(rundir.read_run_config(tiny_roll_run)).config.reward.scales.alive
  )
  assert metrics["physics"] == other


def test_transform_metrics_held_rate_counts_only_transitions_kept_to_the_phase_end():
  from tars3d_mjx import modes

  dt, n = 0.1, 40  # four phases of 1 s: walk, roll, walk, roll
  commanded = np.repeat([0, 1, 0, 1], 10)[:, None].repeat(3, 1)
  performed = commanded.copy()
  done = np.zeros((n, 3))
  # episode 1 reaches roll in the second phase for 3 steps, then falls back to between.
  performed[10:20, 1] = [modes.BETWEEN, 1, 1, 1, modes.BETWEEN] + [modes.BETWEEN] * 5
  # episode 2 falls in the third phase, after walking for a while.
  done[27, 2] = 1.0
  m = evaluate.transform_metrics_from_arrays(
    (commanded, performed, done, np.zeros((n, 3))), dt, settle_steps=3, held_s=0.5
  )
  rows = m["transitions"]
  # walk->roll: three at step 10 (episode 1 reached, not held) and two at step 30 (episode 2 fell before).
  assert rows["walk->roll"]["count"] == 5 and rows["walk->roll"]["success_rate"] == 1.0
  assert rows["walk->roll"]["held_rate"] == pytest.approx(4 / 5)
  # roll->walk at step 20 in all three; episode 2 does not live to that phase's end.
  assert rows["roll->walk"]["count"] == 3 and rows["roll->walk"]["held_rate"] == pytest.approx(2 / 3)
  assert m["fall_rate"] == pytest.approx(1 / 3)
