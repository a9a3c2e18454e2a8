"""The gait classifier: synthetic trajectories of known gait for every label, and the scripted
roll and compass walk in MJX labelled roll and walk."""

from conftest import NUM_ENVS
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tars3d_mjx
from tars3d_mjx import controllers, gaits

T, DT = 500, 0.01
t = np.arange(T) * DT


def synthetic(speed=0.0, turns=0.0, rock=0.0, contacts=None, hips=None, fallen_at=None, yaw_rate=0.0):
  centre = np.stack([speed * t, np.zeros(T), np.full(T, 0.12)], axis=1)
  pitch = 2 * np.pi * turns * t / t[-1] + rock * np.sin(2 * np.pi * 2.0 * t)
  if contacts is None:
    contacts = np.ones((T, 4), bool)
  if hips is None:
    hips = np.zeros((T, 3))
  fallen = np.zeros(T, bool)
  if fallen_at is not None:
    fallen[fallen_at:] = True
  return gaits.Trajectory(
    DT, centre, yaw_rate * t, pitch, hips, contacts, fallen, power_w=np.full(T, 2.0), mass_kg=0.99
  )


def alternating(a, b, hz=1.0, flight=0.0):
  """Contacts alternating between leg sets a and b at `hz` switches... per support, `flight` of each
  half-cycle with no foot down."""
  phase = (t * hz) % 1.0
  c = np.zeros((T, 4), bool)
  first = phase < 0.5 * (1 - flight)
  second = (phase >= 0.5) & (phase < 1 - 0.5 * flight)
  c[np.ix_(first, list(a))] = True
  c[np.ix_(second, list(b))] = True
  return c


def test_every_label_on_synthetic_data():
  assert gaits.classify(synthetic(speed=0.4, fallen_at=300)).label == "fallen"
  roll = gaits.classify(synthetic(speed=0.5, turns=4.0))
  assert roll.label == "roll" and roll.axle_turns == pytest.approx(4.0) and roll.speed_m_s == pytest.approx(0.5, 0.01)
  assert roll.cost_of_transport == pytest.approx(2.0 * 5.0 / (0.99 * 9.81 * 0.5 * t[-1]), rel=0.01)
  hop = gaits.classify(synthetic(speed=0.2, contacts=alternating((0, 1, 2, 3), (0, 1, 2, 3), 2.0, flight=0.4)))
  assert hop.label == "hop" and hop.flight_fraction > 0.3
  assert gaits.classify(synthetic(speed=0.01, rock=0.6)).label == "rock"
  assert gaits.classify(synthetic(speed=0.0)).label == "stuck"
  swing = np.zeros((T, 3))
  swing[:, 0] = 0.6 * np.sin(2 * np.pi * t)  # the left outer hip swings, the right one stays
  assert gaits.classify(synthetic(speed=0.1, hips=swing)).label == "asymmetric"
  pace = gaits.classify(synthetic(speed=0.1, contacts=alternating((0, 2), (1, 3))))
  assert pace.label == "pacing" and pace.support == "diagonal pairs"
  walk = gaits.classify(synthetic(speed=0.15, contacts=alternating((0, 3), (1, 2), hz=1.0), yaw_rate=0.02))
  assert walk.label == "walk" and walk.support == "outer/inner pairs"
  assert walk.stride_s == pytest.approx(1.0, rel=0.05) and walk.contact_sequence.startswith("L1+L4 | L2+L3")
  assert walk.heading_drift_deg == pytest.approx(np.degrees(0.02 * t[-1]))
  hover = gaits.classify(synthetic(speed=0.15, contacts=alternating((0,), (3,))))
  assert hover.label == "walk" and hover.support == "outer legs" and hover.hovering == ("L2", "L3")
  assert gaits.classify(synthetic(speed=0.1)).label == "other"  # moving, all feet down, no pattern
  assert set(gaits.LABELS) == {"fallen", "roll", "hop", "rock", "stuck", "asymmetric", "pacing", "walk", "other"}


def _scripted(compiled_env, name, seconds, act, reset=None):
  env, default_reset, step = compiled_env(name)
  state = (reset or default_reset)(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
  states, memory = [], None
  for _ in range(int(seconds / env.dt)):
    action, memory = act(np.asarray(state.obs), memory)
    state = step(state, jnp.asarray(action, jnp.float32))
    states.append(state)
  return env, gaits.trajectories_from_mjx(env, states)


def test_the_scripted_roll_and_compass_walk_are_labelled_roll_and_walk(compiled_env):
  env, rolls = _scripted(compiled_env, "roll", 4.0, lambda obs, m: (controllers.wheel_roll_action(np, obs), None))
  labels = [gaits.classify(r) for r in rolls]
  seen = [(r.label, r.axle_turns, r.speed_m_s) for r in labels]
  # From random starts the scripted roll does not always get going; where it rolls it is labelled
  # roll, and where it did not it stayed put.
  assert sum(r.label == "roll" for r in labels) >= NUM_ENVS - 1, seen
  assert all(r.label == "roll" or (r.label == "stuck" and abs(r.axle_turns) < 0.1) for r in labels), seen
  # The compass walk from the noise-free start of tests/test_walking.py (its programs are cached).
  quiet = tars3d_mjx.make_env("walk", {"noise.init_vel": 0.0, "noise.init_joint_rad": 0.0, "noise.init_slide_m": 0.0})
  p = controllers.CompassWalkParams()
  _, walks = _scripted(
    compiled_env,
    "walk",
    5.0,
    lambda obs, m: controllers.compass_walk_action(
      np, obs, m if m is not None else controllers.compass_walk_memory(np), p
    ),
    reset=jax.jit(jax.vmap(quiet.reset)),
  )
  labels = [gaits.classify(w) for w in walks]
  seen = [(w.label, w.support, w.switches_hz, w.speed_m_s, w.flight_fraction) for w in labels]
  assert all(w.label == "walk" for w in labels), seen
  assert all(w.support == "outer/inner pairs" for w in labels), seen  # the compass gait's two "legs"
  # The foot geoms are found by name, as many on each leg (plates and their spheres).
  legs = gaits.foot_legs(tars3d_mjx.make_env("walk").mj_model)
  counts = [int((legs == i).sum()) for i in range(4)]
  assert len(set(counts)) == 1 and counts[0] >= 2, counts
