"""Evaluations of trained policies: one compiled program for every checkpoint of a network."""

import jax
import numpy as np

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
