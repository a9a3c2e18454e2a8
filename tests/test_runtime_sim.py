"""The runtime loop in the `sim` backend: sim-to-sim against MJX, the estimator against ground
truth, and the observation pinned to the env's."""

from conftest import compiled
import jax
import mujoco
import numpy as np
import pytest

import tars3d_mjx
from tars3d_mjx import actions, controllers
from tars3d_mjx.runtime import loop
from tars3d_mjx.runtime.estimator import ComplementaryEstimator
from tars3d_mjx.runtime.sim import SimBackend


@pytest.fixture(scope="module")
def roll_env():
  return compiled("roll")[0]


def test_scripted_roll_sim_to_sim(roll_env):
  """The scripted pattern through the runtime (C MuJoCo, estimator, shared observation) rolls
  at the speed it rolls in MJX: 0.276 m/s there (tests/test_rolling.py's deterministic start)."""
  env = roll_env
  spec = env.task_spec
  backend = SimBackend(initial_joints=np.asarray(env.init_joints))
  summary = loop.run(lambda o: controllers.wheel_roll_action(np, o), backend, spec, 10.0)
  assert summary["faults"] == []
  assert summary["forward_speed_m_s"] == pytest.approx(0.276, rel=0.15)


def test_the_estimator_keeps_the_walks_speed_under_sensor_noise():
  """Under the sensor_noise robustness case the leg odometry takes the foot whose velocity agrees
  with the IMU's prediction, among the lowest within a few millimetres. Walking (the shipped
  robust walk through the runtime), a swinging foot is often the lowest by the noisy kinematics:
  the lowest foot alone reads the speed markedly worse."""
  import pathlib

  from tars3d_mjx import robustness
  from tars3d_mjx.runtime.policy import Policy

  policy = Policy.load(pathlib.Path(__file__).resolve().parents[1] / "policies" / "walk_robust.npz")
  spec = policy.spec
  env = tars3d_mjx.make_env("walk")
  backend = SimBackend(
    initial_joints=np.asarray(env.init_joints), mismatch=robustness.case_mismatch(robustness.CASES["sensor_noise"], 0)
  )
  chosen, lowest = ComplementaryEstimator(), ComplementaryEstimator(contact_window_m=0.0)
  targets = backend.read().joint_pos.copy()
  last = np.zeros(7)
  errors = {"chosen": [], "lowest": []}
  for k in range(400):
    meas = backend.read()
    e, e_low = chosen.update(meas), lowest.update(meas)
    truth = backend.ground_truth()["lin_vel"][0]
    action = np.asarray(policy.action(loop.observe(spec, e, meas, np.array([1000.0, 0.0]), last)), float)
    targets = actions.action_to_target(
      np, action, targets, spec.ctrl_low, spec.ctrl_high, spec.locked_mask, spec.locked_value, spec.max_step
    )
    last = np.clip(action, -1, 1)
    backend.write(targets)
    backend.advance()
    if k > 100:
      errors["chosen"].append(e.lin_vel[0] - truth)
      errors["lowest"].append(e_low.lin_vel[0] - truth)
  rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errors.items()}
  assert rms["chosen"] < 0.05 and rms["chosen"] < 0.7 * rms["lowest"], rms


def test_estimator_against_ground_truth(roll_env):
  env = roll_env
  spec = env.task_spec
  backend = SimBackend(initial_joints=np.asarray(env.init_joints))
  est = ComplementaryEstimator()
  targets = backend.read().joint_pos.copy()
  vel_err, height_err = [], []
  for k in range(400):
    meas = backend.read()
    e = est.update(meas)
    truth = backend.ground_truth()
    obs = loop.observe(spec, e, meas, np.array([1000.0, 0.0]), np.zeros(7))
    targets = actions.action_to_target(
      np,
      controllers.wheel_roll_action(np, obs),
      targets,
      spec.ctrl_low,
      spec.ctrl_high,
      spec.locked_mask,
      spec.locked_value,
      spec.max_step,
    )
    backend.write(targets)
    backend.advance()
    if k > 100:
      vel_err.append(e.lin_vel - truth["lin_vel"])
      height_err.append(e.position[2] - truth["centre"][2])
  vel_err = np.array(vel_err)
  assert np.sqrt(np.mean(vel_err[:, 0] ** 2)) < 0.05  # forward speed to 5 cm/s while rolling at ~0.27
  assert np.abs(np.mean(height_err)) < 0.002


def test_leg_odometry_uses_the_contact_legs_own_rate():
  """Each leg's angular velocity from the IMU's and the hip rates equals MuJoCo's at a random
  state: the odometry's rolling-contact speed must use the rate of the leg that touches."""
  import mujoco

  from tars3d_mjx import constants as c
  from tars3d_mjx.runtime.estimator import leg_angular_velocity, quat_to_mat

  backend = SimBackend()
  rng = np.random.default_rng(0)
  backend.data.qpos[backend._qpos[: len(c.HIP_JOINTS)]] = rng.uniform(-1.0, 1.0, len(c.HIP_JOINTS))
  backend.data.qvel[:] = rng.normal(0.0, 2.0, backend.model.nv)
  mujoco.mj_forward(backend.model, backend.data)
  meas = backend.read()
  rot = quat_to_mat(meas.imu_quat)
  hip_vel = meas.joint_vel[: len(c.HIP_JOINTS)]
  assert np.abs(hip_vel).min() > 0.1  # every hip turning: a wrong sign or order would show
  for leg, body in enumerate(c.LEG_BODIES):
    v = np.zeros(6)
    mujoco.mj_objectVelocity(
      backend.model,
      backend.data,
      mujoco.mjtObj.mjOBJ_BODY,
      mujoco.mj_name2id(backend.model, mujoco.mjtObj.mjOBJ_BODY, body),
      v,
      0,
    )
    np.testing.assert_allclose(leg_angular_velocity(rot, rot @ meas.imu_gyro, hip_vel, leg), v[:3], atol=1e-6)


def test_runtime_observation_equals_env_observation(roll_env):
  """With the true state as the 'estimate', the runtime builds the env's observation.

  Compared at reset, where the env has just run the kinematics: after a step, MuJoCo's kinematics
  (xmat, site_xpos) describe the state before the last substep's integration, 2 ms stale."""
  from tars3d_mjx.runtime.estimator import Estimate, quat_to_mat

  env, reset, _ = compiled("roll")  # the session's compiled batch reset; the first env of 4
  spec = env.task_spec
  batch = reset(jax.random.split(jax.random.PRNGKey(4), 4))  # random joints and velocities
  state = jax.tree_util.tree_map(lambda x: x[0], batch)
  backend = SimBackend()
  backend.data.qpos[:] = np.asarray(state.pipeline_state.qpos)
  backend.data.qvel[:] = np.asarray(state.pipeline_state.qvel)
  import mujoco

  mujoco.mj_forward(backend.model, backend.data)
  meas = backend.read()
  truth = backend.ground_truth()
  rot = quat_to_mat(meas.imu_quat)
  est = Estimate(rot, rot @ meas.imu_gyro, truth["lin_vel"], truth["centre"])
  obs = loop.observe(spec, est, meas, np.asarray(state.info["target_xy"]), np.asarray(state.info["last_action"]))
  np.testing.assert_allclose(obs, np.asarray(state.obs), atol=2e-4)


class _FaultyBackend:
  """Wraps the sim backend and injects one fault kind from step `at` on."""

  def __init__(self, inner, kind, at=20):
    self.inner, self.kind, self.at, self.k = inner, kind, at, 0
    self.torque = True
    self.writes = []

  def read(self):
    m = self.inner.read()
    self.k += 1
    if self.k > self.at:
      if self.kind == "timeout":
        m.ok, m.fault = False, "bus timeout"
      elif self.kind == "hardware":
        m.ok, m.fault = False, "servo 4 hardware error: overload"
      elif self.kind == "stale_imu":
        m.imu_stamp_s = m.t_s - 0.2
    return m

  def write(self, targets):
    self.writes.append(np.array(targets))
    self.inner.write(targets)

  def advance(self):
    self.inner.advance()

  def torque_off(self):
    self.torque = False
    self.inner.torque_off()

  def ground_truth(self):
    return self.inner.ground_truth()


@pytest.mark.parametrize("kind", ["timeout", "hardware", "stale_imu"])
@pytest.mark.parametrize("safe_state", ["hold", "torque_off"])
def test_faults_end_in_the_safe_state(roll_env, kind, safe_state):
  env = roll_env
  spec = env.task_spec
  backend = _FaultyBackend(SimBackend(initial_joints=np.asarray(env.init_joints)), kind)
  policy = lambda o: np.random.default_rng(0).uniform(-1, 1, 7)
  summary = loop.run(policy, backend, spec, 0.5, safe_state=safe_state)
  first = summary["faults"][0]
  fault_step = backend.at - 1  # run() reads once before its first period
  assert first["step"] == fault_step  # caught in the very period it appeared
  assert kind.split("_")[0] in first["fault"] or "hardware" in first["fault"]
  if safe_state == "torque_off":
    assert backend.torque is False and len(summary["faults"]) == 1
    assert len(backend.writes) == fault_step  # nothing commanded after the fault
  else:
    held = backend.writes[fault_step:]
    assert len(held) == 50 - fault_step + 1  # each period after the fault, and the hold at the end
    assert all(np.array_equal(w, backend.writes[fault_step - 1]) for w in held)
  with pytest.raises(ValueError, match="valid: hold, torque_off"):
    loop.run(policy, backend, spec, 0.1, safe_state="panic")


def test_ten_thousand_fuzzed_policy_outputs_stay_in_limits(roll_env):
  """Garbage from the policy (NaN, inf, huge, random) for 10,000 periods: every command sent to
  the servos is inside the joint limits and within one period's rate limit of the previous."""
  env = roll_env
  spec = env.task_spec
  backend = _FaultyBackend(SimBackend(initial_joints=np.asarray(env.init_joints)), "none")
  rng = np.random.default_rng(7)
  specials = np.array([np.nan, np.inf, -np.inf, 1e30, -1e30, 0.0])

  def fuzz(obs):
    a = rng.uniform(-3, 3, 7)
    mask = rng.uniform(size=7) < 0.05
    a[mask] = rng.choice(specials, mask.sum())
    return a

  summary = loop.run(fuzz, backend, spec, 100.0)
  writes = np.array(backend.writes)
  assert len(writes) == 10_001  # each period, and the hold at the end
  assert np.all(np.isfinite(writes))
  assert np.all(writes >= spec.ctrl_low - 1e-12) and np.all(writes <= spec.ctrl_high + 1e-12)
  assert np.all(np.abs(np.diff(writes, axis=0)) <= spec.max_step + 1e-9)
  assert summary["faults"] and all(f["action"] == "hold" for f in summary["faults"])


def test_scripted_compass_walk_through_the_runtime():
  """The compass walk through the runtime (C MuJoCo, estimator, shared observation, safety layer)
  from the walk env's start: it walks, at about its MJX speed (0.152 m/s once going)."""
  env = compiled("walk")[0]
  spec = env.task_spec
  backend = SimBackend(initial_joints=np.asarray(env.init_joints))
  mem = [controllers.compass_walk_memory(np)]
  swaps = [0]

  def walker(obs):
    action, new = controllers.compass_walk_action(np, obs, mem[0])
    swaps[0] += int(new.stance_outer != mem[0].stance_outer)
    mem[0] = new
    return action

  summary = loop.run(walker, backend, spec, 10.0)
  assert summary["faults"] == []
  assert backend.ground_truth()["centre"][2] > 0.1  # still up: the axle at about the sole radius
  assert 0.09 < summary["forward_speed_m_s"] < 0.2, summary
  assert 12 <= swaps[0] <= 22, swaps


def test_sim_backend_takes_the_envs_terrain_feet():
  """On the heightfield the runtime collides the feet the env trained with."""
  from tars3d_mjx import constants as c

  physics = {"integrator": "euler", "solver_iterations": 1, "max_contact_points": 8, "terrain_foot_spheres": 3}
  m = SimBackend(scene="terrain", physics=physics).model
  floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM)
  touching = [g for g in range(m.ngeom) if m.geom_contype[g] & m.geom_conaffinity[floor]]
  assert len(touching) == len(c.FOOT_GEOMS) * 2 * 3
  m = SimBackend(scene="terrain", physics={**physics, "terrain_feet": "mesh"}).model
  touching = {
    mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
    for g in range(m.ngeom)
    if m.geom_contype[g] & m.geom_conaffinity[floor]
  }
  assert touching == set(c.FOOT_GEOMS)


@pytest.mark.parametrize("name", ["walk", "roll"])
def test_estimator_tracks_the_shipped_policies_axle_velocity(name, monkeypatch):
  """Along the shipped walk's and roll's own trajectories (the loop fed the true state, so that
  the estimate cannot change the motion), the estimated axle velocity follows the truth: the
  contact leg's slide and the IMU's offset from the axle centre are accounted for."""
  import pathlib

  from tars3d_mjx.runtime import Policy

  policy = Policy.load(pathlib.Path(__file__).resolve().parents[1] / "policies" / f"{name}.npz")
  spec = policy.spec
  backend = SimBackend(
    initial_joints=np.where(spec.locked_mask, spec.locked_value, np.asarray(compiled(name)[0].init_joints))
  )
  errors = []

  class Recording(ComplementaryEstimator):
    def update(self, meas):
      e = super().update(meas)
      errors.append(e.lin_vel - backend.ground_truth()["lin_vel"])
      return e

  monkeypatch.setattr(loop, "ComplementaryEstimator", Recording)
  loop.run(policy.action, backend, spec, 5.0, state="truth")
  err = np.array(errors[50:])  # after the first half second
  rms = np.sqrt(np.mean(err**2, axis=0))
  assert rms[0] < 0.06 and rms[2] < 0.03, rms  # m/s, forward and vertical
  assert abs(err[:, 2].mean()) < 0.01, err[:, 2].mean()  # no drift of the height rate
