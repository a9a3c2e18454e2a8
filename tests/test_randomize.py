"""Domain randomization: the draws, the nominal limit, latency, noise, pushes and the critic's inputs."""

import functools
import json
import pathlib
import types

from conftest import NUM_ENVS
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tars3d_mjx
from tars3d_mjx import constants as c
from tars3d_mjx import observation as obs_lib
from tars3d_mjx import randomize

STEPS = 3


def test_draws_stay_inside_their_ranges_and_differ_between_envs():
  cfg = randomize.default_config(enabled=True)
  f = jax.vmap(lambda k: randomize.draw_factors(cfg, k))(jax.random.split(jax.random.PRNGKey(0), 256))
  f = jax.tree_util.tree_map(np.asarray, f)
  n_hips = len(c.HIP_JOINTS)
  within = lambda x, lo, hi: bool(np.all((x >= lo - 1e-6) & (x <= hi + 1e-6)))
  assert within(f.friction, 1 - cfg.friction, 1 + cfg.friction)
  assert within(f.mass, 1 - cfg.mass, 1 + cfg.mass)
  assert within(f.com_offset, -cfg.com_offset_m, cfg.com_offset_m)
  assert within(f.kp[:, :n_hips], 1 - cfg.hip_kp, 1 + cfg.hip_kp)
  assert within(f.kp[:, n_hips:], 1 - cfg.slide_kp, 1 + cfg.slide_kp)
  assert within(f.force[:, :n_hips], 1 - cfg.hip_torque_sag, 1.0)
  assert within(f.force[:, n_hips:], 1 - cfg.slide_force_sag, 1.0)
  assert within(f.armature, 1 - cfg.armature, 1 + cfg.armature)
  assert within(f.damping, 1 - cfg.damping, 1 + cfg.damping)
  for leaf in jax.tree_util.tree_leaves(f):  # every field varies between envs, and spans its range
    assert np.all(leaf.std(axis=0) > 0)
  assert f.friction.max() - f.friction.min() > cfg.friction  # 256 draws cover most of +- spread


def test_friction_draws_lean_toward_the_slippery_edge_as_configured():
  """factor = 1 - s + 2 s u^p: below x(1 - 0.8 s) with probability 0.1^(1/p)."""
  keys = jax.random.split(jax.random.PRNGKey(1), 4096)
  for power, share in ((1.0, 0.1), (2.0, 0.1**0.5), (3.0, 0.1 ** (1 / 3))):
    cfg = randomize.default_config(enabled=True)
    cfg.friction_power = power
    f = np.asarray(jax.vmap(lambda k, cfg=cfg: randomize.draw_factors(cfg, k).friction)(keys))
    assert f.min() >= 1 - cfg.friction - 1e-6 and f.max() <= 1 + cfg.friction + 1e-6
    low = np.mean(f < 1 - 0.8 * cfg.friction)
    assert abs(low - share) < 0.03, (power, low, share)
  with pytest.raises(ValueError, match="randomize.friction_power = 0"):
    tars3d_mjx.make_env("roll", overrides={"randomize.friction_power": 0.0})


def test_model_fn_batches_only_the_drawn_fields():
  env = tars3d_mjx.make_env("roll", overrides={"randomize.enabled": True})
  sys_v, in_axes = env.randomization_fn()(env.sys, jax.random.split(jax.random.PRNGKey(1), 5))
  assert sys_v.geom_friction.shape == (5,) + env.sys.geom_friction.shape
  assert in_axes.geom_friction == 0 and in_axes.body_mass == 0
  assert jax.tree_util.tree_leaves(in_axes) == [0] * 9  # every other field is shared (None)
  assert sys_v.body_mass.shape == (5, env.mj_model.nbody)
  nominal = np.asarray(env.sys.body_mass)
  ratio = np.asarray(sys_v.body_mass)[:, 1:] / nominal[1:]  # the world body has no mass
  assert np.all(np.abs(ratio - 1) <= env.config.randomize.mass + 1e-6) and ratio.std() > 0
  # Gain and bias of each position actuator scale together: still a servo toward its target.
  gain, bias = np.asarray(sys_v.actuator_gainprm[..., 0]), np.asarray(sys_v.actuator_biasprm[..., 1])
  np.testing.assert_allclose(gain, -bias, rtol=1e-6)


def test_bad_ranges_name_the_key():
  with pytest.raises(ValueError, match="randomize.friction"):
    tars3d_mjx.make_env("roll", overrides={"randomize.friction": 1.5})
  with pytest.raises(ValueError, match="randomize.latency_min_steps"):
    tars3d_mjx.make_env("roll", overrides={"randomize.latency_min_steps": 3, "randomize.latency_steps": 1})
  with pytest.raises(ValueError, match="randomize.mass"):
    tars3d_mjx.make_env("roll", overrides={"randomize.mass": -0.1})


@functools.lru_cache(maxsize=None)
def _randomized():
  """The roll env with the randomization machinery on and every range 0, reset and stepped
  through Brax's domain-randomization wrapper; the env's draws an argument (one compile)."""
  from brax.envs.wrappers import training as brax_training

  env = tars3d_mjx.make_env(
    "roll", overrides={"randomize.enabled": True, **randomize.zero_ranges(), "randomize.latency_steps": 1}
  )
  keys = jax.random.split(jax.random.PRNGKey(7), NUM_ENVS)
  wrapped = brax_training.DomainRandomizationVmapWrapper(env, functools.partial(env.randomization_fn(), rng=keys))

  nominal_draws = env.draws

  @jax.jit
  def run(draws, rng, actions):
    env.draws = draws
    try:
      state = wrapped.reset(jax.random.split(rng, NUM_ENVS))

      def body(s, a):
        s = wrapped.step(s, a)
        return s, (s.pipeline_state.qpos, s.pipeline_state.qvel, s.obs, s.reward, s.info["joint_target"])

      return state.obs, jax.lax.scan(body, state, actions)[1]
    finally:
      env.draws = nominal_draws

  return env, run


def _draws(**changes):
  env, _ = _randomized()
  return env.draws._replace(**{k: jnp.asarray(v, getattr(env.draws, k).dtype) for k, v in changes.items()})


def _actions():
  return jax.random.uniform(jax.random.PRNGKey(3), (STEPS, NUM_ENVS, 7), minval=-1.0, maxval=1.0)


def _nominal(compiled_env, actions):
  _, reset, step = compiled_env("roll")
  state = reset(jax.random.split(jax.random.PRNGKey(11), NUM_ENVS))
  out = []
  for a in actions:
    state = step(state, a)
    out.append((state.pipeline_state.qpos, state.obs, state.reward, state.info["joint_target"]))
  return out


@pytest.mark.xdist_group("randomized_env")  # one worker compiles _randomized()'s program once
def test_with_every_range_at_zero_the_env_is_the_nominal_env(compiled_env):
  """Bit for bit what the randomization machinery makes of zero ranges: each env's drawn model is
  the nominal model and what the policy sees is the clean observation. The rollouts agree to
  float32 rounding: the two envs are different XLA programs, whose fused kernels may round an
  operation differently (a last bit of qpos, which the contact solve carries into the
  velocities at 1e-7)."""
  env, run = _randomized()
  keys = jax.random.split(jax.random.PRNGKey(7), NUM_ENVS)
  drawn, in_axes = env.randomization_fn()(env.sys, keys)
  paths = jax.tree_util.tree_flatten_with_path(in_axes)[0]
  fields = [path[-1].name for path, axis in paths if axis == 0]
  assert len(fields) == 9
  for name in fields:
    nominal_field = np.broadcast_to(np.asarray(getattr(env.sys, name)), np.shape(getattr(drawn, name)))
    np.testing.assert_array_equal(np.asarray(getattr(drawn, name)), nominal_field, err_msg=name)
  actions = _actions()
  obs0, (qpos, _, obs, reward, _) = run(_draws(latency_max=0), jax.random.PRNGKey(11), actions)
  assert set(obs) == {"state", "privileged_state"}
  # No noise, no bias, no delay: the policy's observation is the critic's clean one, bit for bit.
  np.testing.assert_array_equal(np.asarray(obs["state"]), np.asarray(obs["privileged_state"][..., : obs_lib.OBS_SIZE]))
  nominal = _nominal(compiled_env, actions)
  same = functools.partial(np.testing.assert_allclose, rtol=1e-5, atol=1e-5)
  for t, (q, o, r, _) in enumerate(nominal):
    same(np.asarray(qpos[t]), np.asarray(q))
    same(np.asarray(obs["state"][t]), np.asarray(o))
    same(np.asarray(reward[t]), np.asarray(r))
  # The critic sees the clean observation, then the drawn physics: here the nominal one.
  same(np.asarray(obs["privileged_state"][-1][:, : obs_lib.OBS_SIZE]), np.asarray(nominal[-1][1]))
  privileged = np.asarray(obs["privileged_state"][-1][:, obs_lib.OBS_SIZE :])
  assert privileged.shape == (NUM_ENVS, randomize.PRIVILEGED_SIZE)
  np.testing.assert_allclose(privileged[:, 0], env.mj_model.geom_friction[0, 0])
  np.testing.assert_allclose(privileged[:, 1], env.mj_model.body_mass.sum(), rtol=1e-6)


@pytest.mark.xdist_group("randomized_env")  # one worker compiles _randomized()'s program once
def test_latency_delays_the_action_by_whole_control_periods():
  _, run = _randomized()
  actions = _actions()
  _, (qpos, _, obs, _, target) = run(_draws(latency_min=1, latency_max=1), jax.random.PRNGKey(11), actions)
  # One period late is the same as no latency with every action one period later (the queue
  # starts with a zero action).
  shifted = jnp.concatenate([jnp.zeros_like(actions[:1]), actions[:-1]])
  _, (qpos0, _, obs0, _, target0) = run(_draws(latency_max=0), jax.random.PRNGKey(11), shifted)
  np.testing.assert_array_equal(np.asarray(target), np.asarray(target0))
  np.testing.assert_array_equal(np.asarray(qpos), np.asarray(qpos0))
  # What the policy knows of its own last action is not delayed.
  last = obs_lib.OBS_SLICES["last_action"]
  np.testing.assert_array_equal(np.asarray(obs["state"][:, :, last]), np.asarray(actions))


@pytest.mark.xdist_group("randomized_env")  # one worker compiles _randomized()'s program once
def test_observation_noise_and_imu_bias_touch_only_what_the_policy_sees():
  env, run = _randomized()
  actions = _actions()
  noise = jnp.asarray([0.005, 0.05, 0.1, 0.02, 0.02, 0.02, 0.005, 0.1, 0.001])
  noisy = _draws(latency_max=0, noise=noise, gyro_bias=0.03, tilt_bias=0.02)
  _, (qpos, _, obs, reward, _) = run(noisy, jax.random.PRNGKey(11), actions)
  _, (qpos0, _, obs0, reward0, _) = run(_draws(latency_max=0), jax.random.PRNGKey(11), actions)
  np.testing.assert_array_equal(np.asarray(qpos), np.asarray(qpos0))  # the physics is not measured
  np.testing.assert_array_equal(np.asarray(reward), np.asarray(reward0))
  clean = np.asarray(obs0["state"])
  diff = np.abs(np.asarray(obs["state"]) - clean)
  s = obs_lib.OBS_SLICES
  assert np.all(diff[..., s["base_height"]] <= 0.005 + 1e-6) and diff[..., s["base_height"]].max() > 0
  # Vectors read in the tilted board's frame turn by up to the tilt's angle (sqrt 2 x 0.02 rad).
  turn = lambda key: np.sqrt(2) * 0.02 * np.linalg.norm(clean[..., s[key]], axis=-1, keepdims=True)
  assert np.all(diff[..., s["lin_vel"]] <= 0.05 + turn("lin_vel") + 1e-6)
  gyro = (0.1 + np.sqrt(3) * 0.03) * env.config.obs.angular_velocity_scale  # the offset is in the board's frame
  assert np.all(diff[..., s["ang_vel"]] <= gyro + turn("ang_vel") + 1e-6) and diff[..., s["ang_vel"]].max() > 0
  assert np.all(diff[..., s["last_action"]] == 0)
  # The hips' and the slides' encoder noise, each of its own half-width (over the joint's range).
  n_hips = len(c.HIP_JOINTS)
  pos = diff[..., s["dof_pos"]] * np.asarray(env._upper - env._lower) / 2
  assert pos[..., :n_hips].max() > 0.001 and np.all(pos[..., :n_hips] <= 0.005 + 1e-5)
  assert pos[..., n_hips:].max() > 0 and np.all(pos[..., n_hips:] <= 0.001 + 1e-5)
  # The critic's copy of the observation stays clean.
  np.testing.assert_array_equal(
    np.asarray(obs["privileged_state"][..., : obs_lib.OBS_SIZE]),
    np.asarray(obs0["privileged_state"][..., : obs_lib.OBS_SIZE]),
  )


@pytest.mark.xdist_group("randomized_env")  # one worker compiles _randomized()'s program once
def test_pushes_kick_the_base_horizontally():
  _, run = _randomized()
  actions = _actions()
  pushed = _draws(latency_max=0, push_m_s=0.5, push_probability=1.0)
  _, (_, qvel, *_rest) = run(pushed, jax.random.PRNGKey(11), actions)
  _, (_, qvel0, *_rest0) = run(_draws(latency_max=0), jax.random.PRNGKey(11), actions)
  kick = np.linalg.norm(np.asarray(qvel[0, :, :2] - qvel0[0, :, :2]), axis=-1)
  assert np.all(kick > 0) and np.all(kick < 0.5 + 0.1)  # at most 0.5 m/s, less what the step takes off


def test_the_policy_reads_the_measurements_and_the_value_the_privileged_state():
  from brax.training.acme import running_statistics

  from tars3d_mjx import ppo_config

  env = tars3d_mjx.make_env("roll", overrides={"randomize.enabled": True})
  cfg = ppo_config.ppo_config("roll", "tiny")
  kwargs = ppo_config.ppo_train_kwargs(cfg, env)
  assert kwargs["randomization_fn"] is not None
  net = kwargs["network_factory"](
    env.observation_size, env.action_size, preprocess_observations_fn=running_statistics.normalize
  )
  policy = net.policy_network.init(jax.random.PRNGKey(0))
  value = net.value_network.init(jax.random.PRNGKey(0))
  first = lambda p: p["params"]["hidden_0"]["kernel"].shape[0]
  assert first(policy) == obs_lib.OBS_SIZE
  assert first(value) == obs_lib.OBS_SIZE + randomize.PRIVILEGED_SIZE
  nominal = tars3d_mjx.make_env("roll")
  assert "randomization_fn" not in ppo_config.ppo_train_kwargs(cfg, nominal)
  assert nominal.observation_size == obs_lib.OBS_SIZE


def test_the_full_config_trains_randomized_and_old_runs_keep_the_nominal_robot(tmp_path):
  from tars3d_mjx import ppo_config, rundir

  assert "full" in ppo_config.ROBUST_SIZES and "tiny" not in ppo_config.ROBUST_SIZES
  assert "small" not in ppo_config.ROBUST_SIZES
  cfg = tars3d_mjx.default_config("roll").to_dict()
  del cfg["randomize"]  # a run saved before the key existed
  env = rundir.env_from_run({"task": "roll", "env_config": cfg})
  assert env.config.randomize.enabled is False and not env.privileged_critic
  # A randomized run saved before the slides had their own encoder noise drew the hips' for them.
  cfg = tars3d_mjx.default_config("roll").to_dict()
  cfg["randomize"].update(enabled=True, noise_joint_pos=0.004)
  del cfg["randomize"]["noise_slide_pos_m"], cfg["randomize"]["imu_tilt_model"], cfg["randomize"]["friction_power"]
  env = rundir.env_from_run({"task": "roll", "env_config": cfg})
  assert env.config.randomize.noise_slide_pos_m == 0.004
  assert env.config.randomize.imu_tilt_model == "fields"  # the tilt added to roll and pitch, as it trained
  assert env.config.randomize.friction_power == 1.0  # uniform friction draws, as it trained
  assert tars3d_mjx.default_config("roll").randomize.noise_slide_pos_m == randomize.RANGES["noise_slide_pos_m"]


def test_the_sim_backend_steps_the_training_physics_and_the_case_mismatch():
  from tars3d_mjx import robustness
  from tars3d_mjx.runtime.sim import Mismatch, SimBackend

  env = tars3d_mjx.make_env("roll")
  physics = {k: env.config.physics[k] for k in ("integrator", "solver_iterations", "max_contact_points")}
  nominal = SimBackend(initial_joints=env.init_joints)
  trained = SimBackend(initial_joints=env.init_joints, physics=physics)
  assert trained.model.opt.integrator == mujoco_integrator(physics["integrator"])
  assert trained.model.opt.iterations == physics["solver_iterations"] != nominal.model.opt.iterations
  case = robustness.CASES["combined"]
  weak = SimBackend(initial_joints=env.init_joints, mismatch=robustness.case_mismatch(case, seed=0))
  np.testing.assert_allclose(weak.model.geom_friction[:, 0], nominal.model.geom_friction[:, 0] * case["friction"])
  robot = slice(1, None)
  np.testing.assert_allclose(weak.model.body_mass[robot], nominal.model.body_mass[robot] * case["mass"])
  hips = slice(0, len(c.HIP_JOINTS))
  np.testing.assert_allclose(weak.model.actuator_forcerange[hips], nominal.model.actuator_forcerange[hips] * 0.8)
  # Latency: a target reaches the servos `latency_steps` periods after it was written.
  late = SimBackend(initial_joints=env.init_joints, mismatch=Mismatch(latency_steps=2))
  written = [env.init_joints + 0.01 * k for k in range(1, 5)]
  applied = []
  for target in written:
    late.write(target)
    applied.append(late.data.ctrl.copy())
    late.advance()
  np.testing.assert_allclose(applied[2], written[0])
  np.testing.assert_allclose(applied[3], written[1])
  # Noise and IMU bias reach the measurement, not the state.
  noisy = SimBackend(
    initial_joints=env.init_joints,
    mismatch=Mismatch(noise_joint_pos=0.01, noise_slide_pos_m=0.001, imu_bias=(0.05, 0, 0, 0, 0)),
  )
  m = noisy.read()
  error = np.abs(m.joint_pos - noisy.data.qpos[nominal._qpos])
  n_hips = len(c.HIP_JOINTS)
  assert 0.001 < error[:n_hips].max() <= 0.01  # the hips' half-width
  assert 0 < error[n_hips:].max() <= 0.001  # the slides' own
  np.testing.assert_allclose(m.imu_gyro[0] - noisy.data.qvel[3], 0.05)


def test_a_moved_centre_of_mass_moves_it_in_c_mujoco_as_in_mjx():
  """The com_forward case: C MuJoCo skips body_ipos for bodies compiled as `sameframe`, so the
  runtime must clear the mark where the offset moves the centre of mass."""
  import mujoco

  from tars3d_mjx import robustness
  from tars3d_mjx.runtime.sim import SimBackend

  env = tars3d_mjx.make_env("roll")
  case = robustness.CASES["com_forward"]
  nominal = SimBackend(initial_joints=env.init_joints)
  shifted = SimBackend(initial_joints=env.init_joints, mismatch=robustness.case_mismatch(case, seed=0))
  for b in (nominal, shifted):
    mujoco.mj_forward(b.model, b.data)
  legs = randomize.Indices(env.mj_model).legs
  moved = np.linalg.norm(shifted.data.xipos[legs] - nominal.data.xipos[legs], axis=1)
  np.testing.assert_allclose(moved, case["com_offset_m"], rtol=1e-6)  # MJX's xipos: xpos + xmat @ body_ipos
  others = np.setdiff1d(np.arange(env.mj_model.nbody), legs)
  np.testing.assert_array_equal(shifted.data.xipos[others], nominal.data.xipos[others])


def mujoco_integrator(name):
  from tars3d_mjx.envs.base import INTEGRATORS

  return INTEGRATORS[name]


def test_cases_are_defined_once_and_unknown_ones_are_named():
  from tars3d_mjx import robustness

  assert robustness.check_cases(["latency"]) == ["nominal", "latency"]
  with pytest.raises(ValueError, match="unknown robustness case.*valid: nominal"):
    robustness.check_cases(["icy"])
  for name, case in robustness.CASES.items():
    assert set(case) <= set(robustness.CASE_KEYS), name
  # The edges come from the robust profile's ranges.
  assert robustness.CASES["friction_low"]["friction"] == pytest.approx(1 - randomize.RANGES["friction"])
  cfg = robustness.case_randomize_config(robustness.CASES["latency"])
  assert cfg.latency_min_steps == cfg.latency_steps == randomize.RANGES["latency_steps"]


def test_the_robustness_report_of_a_tiny_policy(tiny_roll_run, tmp_path):
  from tars3d_mjx import robustness

  rep = robustness.report(
    tiny_roll_run, cases=["latency", "combined"], episodes=2, starts=1, seconds=0.3, progress=False
  )
  assert list(rep["mjx"]) == ["nominal", "latency", "combined"] == list(rep["runtime"])
  assert rep["trained_with"] == "nominal" and rep["physics"]["integrator"] == "euler"
  for table in (rep["mjx"], rep["runtime"]):
    assert table["nominal"]["speed_vs_nominal"] == pytest.approx(1.0)
    for metrics in table.values():
      assert np.isfinite(metrics["forward_speed_m_s"]) and 0 <= metrics["fall_rate"] <= 1
  assert rep["mjx"]["nominal"]["episodes"] == 2 and rep["runtime"]["nominal"]["episodes"] == 1
  # The nominal case in the randomized env equals a plain evaluation of the run.
  from tars3d_mjx import evaluate

  plain = evaluate.evaluate(tiny_roll_run, episodes=2, seconds=0.3)
  assert rep["mjx"]["nominal"]["forward_speed_m_s"] == pytest.approx(plain["forward_speed_m_s"], abs=1e-6)
  robustness.write(rep, tmp_path / "r.json", tmp_path / "r.md")
  assert "| latency |" in (tmp_path / "r.md").read_text()
  robustness.plot({"tiny": rep}, tmp_path / "r.png")
  assert (tmp_path / "r.png").read_bytes()[:4] == b"\x89PNG"
  # Two runs side by side: one row per case, each run's MJX then runtime cells.
  other = {**rep, "runtime": {k: v for k, v in rep["runtime"].items() if k != "combined"}}
  table = robustness.side_by_side({"a (nominal)": rep, "b (nominal)": other}).splitlines()
  assert table[2] == "| case | MJX a (nominal) | MJX b (nominal) | runtime a (nominal) | runtime b (nominal) |"
  latency = rep["mjx"]["latency"]
  row = next(line for line in table if line.startswith("| latency |"))
  assert row.count(f"{latency['speed_vs_nominal']:.2f} ({latency['forward_speed_m_s']:.3f} m/s)") == 2
  assert next(line for line in table if line.startswith("| combined |")).endswith("| not run |")


def test_the_robustness_report_of_a_policy_file_is_that_of_its_run(tiny_roll_run, tmp_path):
  """A policy file alone (e.g. a shipped one): the same cases in MJX and through the runtime, in
  its task's default env; for a run trained in that env, the run's own report."""
  from tars3d_mjx import export, robustness

  path = export.export(tiny_roll_run, tmp_path / "policy.npz")
  kw = dict(cases=["latency"], episodes=2, starts=1, seconds=0.3, progress=False)
  from_file, from_run = robustness.report(path, **kw), robustness.report(tiny_roll_run, **kw)
  assert from_file["trained_with"] == "a policy file" and from_file["task"] == "roll" and from_file["step"] is None
  assert "(roll, a policy file in the task's default env)" in robustness.markdown(from_file)
  for half in ("mjx", "runtime"):
    for case in ("nominal", "latency"):
      mine, theirs = from_file[half][case], from_run[half][case]
      assert mine["forward_speed_m_s"] == pytest.approx(theirs["forward_speed_m_s"], abs=1e-4), (half, case)
      assert mine["fall_rate"] == theirs["fall_rate"]
  with pytest.raises(ValueError, match="a commanded \\(transform\\) policy"):
    robustness.policy_file_run(pathlib.Path(__file__).resolve().parents[1] / "policies" / "transform.npz")


def test_runtime_episodes_in_worker_processes_give_the_same_report(tiny_roll_run, tmp_path):
  from tars3d_mjx import export, robustness, rundir
  from tars3d_mjx.runtime.policy import Policy

  policy = Policy.load(export.export(tiny_roll_run, tmp_path / "p.npz"))
  env = rundir.env_from_run(rundir.read_run_config(tiny_roll_run))
  run = lambda workers: robustness.runtime_cases(
    policy, policy.spec, env.config, env.init_joints, ["nominal", "latency"], 2, 0.2, seed=3, workers=workers
  )
  assert run(2) == run(1)
  with pytest.raises(ValueError, match="workers = 0"):
    run(0)


def test_the_traction_a_gait_asks_for_and_reports_side_by_side(tiny_roll_run, tmp_path):
  """benchmarks/traction.py reads each contact's force on floors of the friction asked for;
  benchmarks/robustness_merge.py puts single-run reports side by side, the same cases only."""
  import sys

  from tars3d_mjx import export, robustness

  sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
  import robustness_merge
  import traction

  policy = export.export(tiny_roll_run, tmp_path / "policy.npz")
  rows = traction.traction(tiny_roll_run, [1.0, 0.5], starts=1, seconds=0.3, policy_path=policy)
  assert [r["mu"] for r in rows] == pytest.approx([c.GROUND_FRICTION, 0.5 * c.GROUND_FRICTION])
  for r in rows:
    assert 0 < r["mean_traction_ratio"] <= r["mu"] + 1e-6
    assert 0 <= r["load_share_at_cone_edge"] <= 1 and 0 <= r["load_share_above_0.5"] <= 1
  assert rows[1]["load_share_above_0.5"] < 0.01  # a 0.5 floor gives no contact more than 0.5
  rep = robustness.report(tiny_roll_run, cases=["latency"], episodes=2, starts=1, seconds=0.2, progress=False)
  other = {**rep, "run": "runs/other"}
  merged = robustness_merge.merge([rep, other])
  assert list(merged["reports"]) == [f"{tiny_roll_run} (nominal)", "runs/other (nominal)"]
  with pytest.raises(ValueError, match="cases"):
    robustness_merge.merge([rep, {**other, "mjx": {"nominal": rep["mjx"]["nominal"]}}])
  with pytest.raises(ValueError, match="--labels"):  # one run reported on two machines
    robustness_merge.merge([rep, rep])
  merged = robustness_merge.merge([rep, rep], labels=["machine A", "machine B"])
  assert list(merged["reports"]) == [f"{tiny_roll_run} (machine A)", f"{tiny_roll_run} (machine B)"]
  with pytest.raises(ValueError, match="1 labels for 2 reports"):
    robustness_merge.merge([rep, rep], labels=["machine A"])


def test_the_combined_case_split_into_its_parts_through_the_runtime(tmp_path):
  """benchmarks/combined_parts.py: half friction, then each other factor of the combined case
  added to it, the others alone and the combined case; runtime episodes of a policy file only."""
  import json
  import sys

  from tars3d_mjx import robustness

  sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
  import combined_parts

  cases = combined_parts.part_cases()
  assert cases["combined"] == robustness.CASES["combined"] and cases["friction_low"] == robustness.CASES["friction_low"]
  assert cases["friction_low + latency"] == {
    "friction": robustness.CASES["friction_low"]["friction"],
    "latency_steps": robustness.CASES["latency"]["latency_steps"],
  }
  assert "friction" not in cases["combined without friction_low"]
  out = tmp_path / "parts.json"
  policy = pathlib.Path(__file__).resolve().parents[1] / "policies" / "roll_cpu.npz"
  assert combined_parts.main([str(policy), "--starts", "1", "--seconds", "0.3", "--json", str(out)]) == 0
  (result,) = json.loads(out.read_text())["results"]
  assert result["task"] == "roll" and list(result["runtime"]) == list(cases)
  assert result["runtime"]["nominal"]["speed_vs_nominal"] == 1.0
  # The same episodes as the robustness report's own runtime cases, where a case is one of them.
  env = tars3d_mjx.make_env("roll", overrides={"randomize.enabled": True})
  from tars3d_mjx.runtime import Policy

  p = Policy.load(policy)
  own = robustness.runtime_cases(p, p.spec, env.config, env.init_joints, ["latency"], 1, 0.3)
  parts = robustness.runtime_cases(
    p, p.spec, env.config, env.init_joints, ["late"], 1, 0.3, cases={"late": robustness.CASES["latency"]}
  )
  assert own["latency"] == parts["late"]


def test_a_runtime_episode_falls_by_the_env_rules_and_says_when():
  from tars3d_mjx import robustness
  from tars3d_mjx.runtime import Policy

  env = tars3d_mjx.make_env("roll")
  spec = Policy.load(pathlib.Path(__file__).resolve().parents[1] / "policies" / "roll.npz").spec
  up, axle = np.array([0.0, 0.0, 0.1]), np.array([0.0, 1.0, 0.0])
  legs = np.tile([0.0, 0.0, 1.0], (4, 1))
  history = [(up + [0.01 * k, 0, 0], axle, legs, 1.0) for k in range(10)]
  ok = robustness.episode_outcome(history, up, spec, env.config, 1.0)
  assert not ok["fell"] and ok["fall_s"] is None
  # The axle drops below its limit at the last step: a fall, 10 control periods in.
  low = history[:-1] + [(np.array([0.09, 0.0, 0.01]), axle, legs, 1.0)]
  fell = robustness.episode_outcome(low, up, spec, env.config, 1.0)
  assert fell["fell"] and fell["fall_s"] == pytest.approx(10 * c.CONTROL_DT_S)


def test_a_tilted_imu_board_reads_in_the_env_as_in_the_runtime():
  """randomize.imu_tilt_model "rotation": the policy's orientation-derived inputs (heading,
  angles, up and heading projections, body rates) are those the runtime derives from the tilted
  quaternion and offset gyro the `sim` backend reports; zero bias reads the clean state exactly."""
  from tars3d_mjx.runtime import loop
  from tars3d_mjx.runtime.estimator import Estimate, quat_to_mat
  from tars3d_mjx.runtime.sim import _rotate_small

  env = tars3d_mjx.make_env("walk", overrides={"randomize.enabled": True, **randomize.zero_ranges()})
  assert env.config.randomize.imu_tilt_model == "rotation"
  with pytest.raises(ValueError, match="imu_tilt_model = 'tilted'; valid: rotation, fields"):
    tars3d_mjx.make_env("walk", overrides={"randomize.imu_tilt_model": "tilted"})

  def observe(data, info):
    kin = env._kinematics(data)
    return env._observation(data, kin, info, env._projections(data, kin, info), previous=None)

  state = jax.jit(env.reset)(jax.random.PRNGKey(5))
  data = state.pipeline_state
  observe = jax.jit(observe)
  tilt, gyro = np.array([0.05, -0.04]), np.array([0.03, -0.02, 0.01])
  info = {**state.info, "imu_bias": jnp.asarray(np.concatenate([gyro, tilt]), jnp.float32)}
  clean = observe(data, {**state.info, "imu_bias": jnp.zeros(5)})
  np.testing.assert_array_equal(np.asarray(clean["state"]), np.asarray(clean["privileged_state"][: obs_lib.OBS_SIZE]))
  measured = np.asarray(observe(data, info)["state"])
  # The runtime's view of the same state through the tilted board.
  root = int(env._leg_ids[0])
  rot = quat_to_mat(_rotate_small(np.asarray(data.xquat[root], float), np.array([tilt[0], 0.0, tilt[1]])))
  omega = rot @ (np.asarray(data.qvel[3:6]) + gyro)
  centre = np.asarray(data.site_xpos[env._axle_site])
  lever = np.cross(omega, centre - np.asarray(data.xpos[root]))
  est = Estimate(rot=rot, omega=omega, lin_vel=np.asarray(data.qvel[0:3]) + lever, position=centre)
  meas = types.SimpleNamespace(
    joint_pos=np.asarray(data.qpos[env._qpos_idx]), joint_vel=np.asarray(data.qvel[env._qvel_idx])
  )
  runtime = loop.observe(env.task_spec, est, meas, np.asarray(info["target_xy"]), np.zeros(7))
  np.testing.assert_allclose(measured, runtime, atol=2e-5)
  s = obs_lib.OBS_SLICES
  moved = [
    k
    for k in ("yaw", "roll", "up_proj", "base_pitch_sin")
    if np.abs(measured[s[k]] - clean["state"][s[k]]).max() > 1e-3
  ]
  assert {"roll", "up_proj"} <= set(moved), moved  # the tilt shows where the runtime shows it


def test_the_robustness_bar_names_what_misses_it():
  """The bar on measured reports (benchmarks/results/robustness_roll_latency_h200.json): the
  latency-leaned 0.60 m/s roll keeps >= 0.80 in every runtime case but rolls under 90 % of the
  nominal-trained roll's 0.687 m/s; the shipped roll misses in the combined case."""
  from tars3d_mjx import robustness

  path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "robustness_roll_latency_h200.json"
  reports = {k.split(" ")[0]: v for k, v in json.loads(path.read_text())["reports"].items()}
  slow, shipped = reports["runs/roll_late060_s0"], reports["runs/roll_traction062_s0"]
  verdict = robustness.bar(slow)
  assert verdict["passed"] and verdict["failing"] == [] and verdict["nominal_ok"] is None
  assert "met (nominal speed not judged" in robustness.bar_line(slow, verdict)
  verdict = robustness.bar(slow, reference_speed=0.687)
  assert not verdict["passed"] and verdict["failing"] == [] and verdict["nominal_ok"] is False
  assert "nominal 0.582 m/s is 85% of the reference's 0.687" in robustness.bar_line(slow, verdict)
  verdict = robustness.bar(shipped, reference_speed=0.687)
  assert verdict["failing"] == ["combined"] and verdict["nominal_ok"] is True and not verdict["passed"]
  assert "missed: combined 0.76 of nominal, falls 0%" in robustness.bar_line(shipped, verdict)
  assert robustness.bar(shipped, keep=0.75)["passed"]  # a looser bar
  # A case with falls fails however fast; the nominal case is held to its falls.
  falling = {
    **shipped,
    "runtime": {**shipped["runtime"], "nominal": {**shipped["runtime"]["nominal"], "fall_rate": 0.1}},
  }
  assert robustness.bar(falling, keep=0.7)["failing"] == ["nominal"]
  with pytest.raises(ValueError, match=r"bar keep = 1.5 must be within \[0, 1\]"):
    robustness.bar(shipped, keep=1.5)
  with pytest.raises(ValueError, match=r"unknown bar limit\(s\) \['speed'\]; valid: keep, max_falls, within"):
    robustness.bar(shipped, speed=0.5)
  with pytest.raises(ValueError, match="bar half 'sim'; valid: runtime, mjx"):
    robustness.bar(shipped, "sim")
  with pytest.raises(ValueError, match="has no runtime cases"):
    robustness.bar({**shipped, "runtime": {}})
  with pytest.raises(ValueError, match="reference speed = 0.0 m/s must be > 0"):
    robustness.bar(shipped, reference_speed=0.0)


def test_robustness_bar_arguments_are_checked_before_anything_runs(tmp_path, capsys):
  from tars3d_mjx import cli

  with pytest.raises(SystemExit, match="--reference is the bar's reference speed: give --bar too"):
    cli.main(["robustness", str(tmp_path), "--reference", "0.6"])
  with pytest.raises(SystemExit, match="--bar runtime judges the runtime cases, which --no-runtime skips"):
    cli.main(["robustness", str(tmp_path), "--no-runtime", "--bar"])
  with pytest.raises(
    ValueError, match="--reference 'fast' is neither a speed in m/s nor one of the runs reported: a, b"
  ):
    cli._bar_reference("fast", ["a", "b"], [], "runtime")
  reports = [{"runtime": {"nominal": {"forward_speed_m_s": 0.7}}}, {"runtime": {"nominal": {"forward_speed_m_s": 0.6}}}]
  assert cli._bar_reference("b", ["a", "b"], reports, "runtime") == 0.6
  assert cli._bar_reference("0.687", ["a", "b"], reports, "runtime") == 0.687
  assert cli._bar_reference(None, ["a"], reports, "runtime") is None
