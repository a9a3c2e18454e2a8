"""Every registered env under jit(vmap); action mapping; NaN handling; registry errors."""

import functools

from conftest import NUM_ENVS
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import tars3d_mjx
from tars3d_mjx import compat, rewards
from tars3d_mjx import constants as c
from tars3d_mjx.observation import OBS_SIZE, OBS_SLICES

mjx = compat.import_mjx()


@pytest.mark.parametrize("name", tars3d_mjx.ENV_NAMES)
def test_reset_and_step_finite(compiled_env, name):
  env, reset, step = compiled_env(name)
  state = reset(jax.random.split(jax.random.PRNGKey(1), NUM_ENVS))
  assert state.obs.shape == (NUM_ENVS, env.policy_observation_size) == (NUM_ENVS, env.observation_size)
  assert env.policy_observation_size == OBS_SIZE + (2 if name == "transform" else 0)
  key = jax.random.PRNGKey(2)
  types = lambda s: jax.tree_util.tree_map(lambda x: (x.dtype, x.weak_type, x.shape), s)
  reset_types = types(state)
  for _ in range(5):
    key, k = jax.random.split(key)
    state = step(state, jax.random.uniform(k, (NUM_ENVS, env.action_size), minval=-1, maxval=1))
  # The state a step returns has the types of the one reset returns (weak types included), so
  # the jitted step compiles once, not again on its second call.
  assert types(state) == reset_types
  assert step._cache_size() == 1
  assert np.all(np.isfinite(state.obs)) and np.all(np.isfinite(state.reward))
  for term in env.REWARD_TERMS:
    assert state.metrics[f"reward/{term}"].shape == (NUM_ENVS,)
  # The logged terms add up to the reward on steps that did not terminate.
  total = sum(state.metrics[f"reward/{t}"] for t in env.REWARD_TERMS)
  alive = state.done == 0
  np.testing.assert_allclose(np.asarray(total)[alive], np.asarray(state.reward)[alive], rtol=1e-5, atol=1e-5)
  # It is standing or rolling upright after 50 ms, not lying down.
  assert np.all(np.asarray(state.obs[:, OBS_SLICES["base_height"]]) > 0.1)


def test_action_mapping_ranges_and_rate_limits(compiled_env):
  env, _, _ = compiled_env("walk")
  prev = jnp.zeros(7)
  full = env.action_to_target(jnp.ones(7), prev)
  # One 10 ms step: hips move at most 6 rad/s * 0.01 s, slides 78 mm/s * 0.01 s.
  np.testing.assert_allclose(full, [0.06] * 3 + [0.00078] * 4, rtol=1e-6)
  target = prev
  for _ in range(200):  # 2 s: long enough to reach any target
    target = env.action_to_target(jnp.full(7, 5.0), target)  # out-of-range action is clipped
  np.testing.assert_allclose(target, [c.HIP_RANGE_RAD] * 3 + [c.SLIDE_RANGE_M[1]] * 4, rtol=1e-6)
  for _ in range(200):
    target = env.action_to_target(-jnp.ones(7), target)
  np.testing.assert_allclose(target, [-c.HIP_RANGE_RAD] * 3 + [c.SLIDE_RANGE_M[0]] * 4, rtol=1e-6)
  # A hip move inside the rate limit arrives in one step; a slide move beyond it is cut:
  # a = 0 on a slide is the middle of -17..+16 mm, -0.5 mm, 1.0 mm from 0.5 mm, cut to 0.78 mm.
  near = env.action_to_target(jnp.array([0.01, 0, 0, 0, 0, 0, 0.0]), jnp.array([0.02, 0, 0, 0.0005, 0, 0, 0]))
  assert float(near[0]) == pytest.approx(0.01 * c.HIP_RANGE_RAD, rel=1e-5)
  assert float(near[3]) == pytest.approx(0.0005 - 0.00078, rel=1e-4)


def test_roll_locks_outer_hips(compiled_env):
  env, reset, step = compiled_env("roll")
  target = env.action_to_target(-jnp.ones(7), jnp.array([np.pi / 2, 0, np.pi / 2, 0, 0, 0, 0]))
  assert float(target[0]) == pytest.approx(np.pi / 2) and float(target[2]) == pytest.approx(np.pi / 2)
  assert float(target[1]) == pytest.approx(-0.06)


def test_nonfinite_state_never_leaves_the_env(compiled_env):
  env, reset, step = compiled_env("walk")
  state = reset(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
  # A finite state whose next physics step overflows: a 1e38 N push on env 1's base.
  bad = state.pipeline_state.qfrc_applied.at[1, 0].set(1e38)
  state = state.replace(pipeline_state=state.pipeline_state.replace(qfrc_applied=bad))
  out = step(state, jnp.zeros((NUM_ENVS, 7)))
  assert np.all(np.isfinite(out.obs)) and np.all(np.isfinite(out.reward))
  np.testing.assert_array_equal(out.metrics["nonfinite"], [0, 1, 0, 0])
  assert float(out.done[1]) == 1.0 and float(out.reward[1]) == 0.0
  np.testing.assert_array_equal(out.pipeline_state.qpos[1], state.pipeline_state.qpos[1])


def test_heading_offset_moves_the_target():
  env = tars3d_mjx.make_env("walk", {"task.heading_offset_deg": 90.0})
  np.testing.assert_allclose(env.task_spec.target_dir, [0.0, 1.0], atol=1e-7)
  state = jax.jit(env.reset)(jax.random.PRNGKey(0))
  np.testing.assert_allclose(state.info["target_xy"], [0.0, 1000.0], atol=1e-3)
  assert float(state.obs[OBS_SLICES["angle_to_target"]][0]) == pytest.approx(np.pi / 2, abs=1e-3)


def test_unknown_env_and_config_key_are_named():
  with pytest.raises(ValueError, match=r"unknown env 'swim'.*walk, roll, terrain"):
    tars3d_mjx.make_env("swim")
  with pytest.raises(ValueError, match=r"unknown .*key 'reward.scales.headng'.*reward.scales.heading"):
    tars3d_mjx.make_env("walk", {"reward.scales.headng": 0.5})
  with pytest.raises(ValueError, match=r"'episode_length' expects int"):
    tars3d_mjx.make_env("walk", {"episode_length": "long"})
  with pytest.raises(ValueError, match=r"locked hip index 5"):
    tars3d_mjx.make_env("walk", {"task.locked_hips": ((5, 0.0),)})
  with pytest.raises(ValueError, match=r"physics.integrator 'rk4'; valid choices: implicitfast, euler"):
    tars3d_mjx.make_env("roll", {"physics.integrator": "rk4"})
  with pytest.raises(ValueError, match=r"physics.solver_iterations must be a whole number >= 1, got 0"):
    tars3d_mjx.make_env("roll", {"physics.solver_iterations": 0})
  with pytest.raises(ValueError, match=r"physics.terrain_feet 'wheels'; valid choices: spheres, mesh"):
    tars3d_mjx.make_env("terrain", {"physics.terrain_feet": "wheels"})
  old = tars3d_mjx.make_env(
    "roll", {"physics.integrator": "implicitfast", "physics.solver_iterations": 2, "physics.max_contact_points": 6}
  )
  assert old.mj_model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
  assert old.mj_model.opt.iterations == 2 and old.mjx_model.opt.iterations == 2
  assert old.mj_model.numeric("max_contact_points").data[0] == 6
  # A cost given a positive scale would be paid for: refused, naming the term and the sign.
  with pytest.raises(ValueError, match=r"reward.scales.energy = 0.05 would pay for the energy cost.*<= 0"):
    tars3d_mjx.make_env("roll", {"reward.scales.energy": 0.05})


def test_configs_are_fresh_each_call():
  a = tars3d_mjx.default_config("roll")
  a.reward.scales.spin = 99.0
  assert tars3d_mjx.default_config("roll").reward.scales.spin != 99.0


def test_kinematics_match_mujoco_velocities(compiled_env):
  """The heading-frame velocities agree with MuJoCo's own object velocity of the axle centre."""
  import mujoco
  from mujoco import mjx

  env, _, _ = compiled_env("walk")
  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[3:7] = [np.cos(0.3), 0.0, 0.0, np.sin(0.3)]  # yawed 0.6 rad
  d.qvel[:6] = [0.2, -0.1, 0.05, 0.3, 1.5, -0.4]
  mujoco.mj_forward(m, d)
  vel = np.zeros(6)
  mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, env.axle_site_id, vel, 0)
  kin = env.kinematics(mjx.put_data(m, d, impl="jax"))
  frame = np.asarray(kin.frame)
  np.testing.assert_allclose(np.asarray(kin.ang_vel_b), frame @ vel[:3], atol=1e-5)
  np.testing.assert_allclose(np.asarray(kin.lin_vel_b), frame @ vel[3:], atol=1e-5)
  assert float(kin.yaw) == pytest.approx(0.6, abs=1e-5)


@pytest.mark.parametrize(
  "name, turned_deg, fallen",
  [
    ("walk", 30, False),
    ("walk", 70, True),
    ("walk", 180, False),  # 180: the symmetric block upside down
    ("roll", 70, False),
    ("roll", 135, False),
  ],
)
def test_walk_falls_when_it_goes_over_its_feet_roll_does_not(compiled_env, name, turned_deg, fallen):
  """Turning the whole robot about its axle (the hip axis, world y at rest) is rolling: a fall for
  `walk` once the mean leg axis passes 60 deg from vertical, the point of `roll`."""
  from mujoco import mjx

  env, _, _ = compiled_env(name)
  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(env.init_qpos)
  d.qpos[2] = 0.3  # well above the axle-height limit
  half = np.radians(turned_deg) / 2
  d.qpos[3:7] = [np.cos(half), 0.0, np.sin(half), 0.0]
  mujoco.mj_forward(m, d)
  kin = env.kinematics(mjx.put_data(m, d, impl="jax"))
  assert abs(float(kin.roll)) < 1e-6  # the axle stays level: only the leg-axis rule can fire
  assert bool(env.fallen(kin)) is fallen


def test_drop_settles_on_its_feet_in_mjx(compiled_env):
  """The env's own MJX physics (integrator, solver iterations, contacts kept), not C MuJoCo's:
  dropped from 2 cm it comes to rest standing, no deep penetration, no blow-up."""
  from mujoco import mjx

  env, _, _ = compiled_env("walk")
  m = env.mj_model
  data = mjx.make_data(m).replace(qpos=jnp.asarray(m.qpos0).at[2].add(0.02), ctrl=jnp.zeros(m.nu))

  def run(d):
    def body(d, _):
      d = mjx.step(env.mjx_model, d)
      contact = d._impl.contact if hasattr(d, "_impl") else d.contact
      return d, (jnp.min(contact.dist), d.qvel)

    return jax.lax.scan(body, d, None, length=int(1.5 / m.opt.timestep))

  data, (dist, qvel) = jax.jit(run)(data)
  qvel = np.asarray(qvel)[-int(0.5 / m.opt.timestep) :]  # the last half second
  assert np.all(np.isfinite(np.asarray(data.qpos)))
  assert float(dist.min()) > -0.005
  # At rest on the bottom plates; the block on arc feet may still roll slowly (neutral, like a
  # wheel), but the joints hold still: the iteration-1 implicitfast solver failed exactly here
  # (joints' RMS velocity 0.28 over the last second of 3 s: benchmarks/physics_checks.py).
  assert float(data.qpos[2]) == pytest.approx(c.ARC_RADIUS_M, abs=0.004)
  joints = np.sqrt((qvel[:, 6:] ** 2).mean(axis=0))
  assert joints.max() < 0.05, joints
  assert np.abs(qvel[:, 2]).max() < 0.02  # no hopping
  leg_z = np.asarray(data.xmat[env.leg_body_ids[0]]).reshape(3, 3)[:, 2]
  assert leg_z[2] > 0.99


def test_progress_is_isaaclabs_potential_over_the_physics_step(compiled_env):
  """IsaacLab's `LocomotionEnv`: potential = -|target - base|_xy / sim.dt, progress = its gain over
  a control step, i.e. (decimation x speed to target); recomputed here from the raw MJX states."""
  env, reset, step = compiled_env("roll")
  assert env.config.reward.progress_dt == "physics"
  state = reset(jax.random.split(jax.random.PRNGKey(3), NUM_ENVS))
  site = env.axle_site_id
  for _ in range(3):
    before = np.asarray(state.pipeline_state.site_xpos[:, site, :2])
    state = step(state, jnp.full((NUM_ENVS, env.action_size), 0.5, jnp.float32))  # not weak: the compiled step
    after = np.asarray(state.pipeline_state.site_xpos[:, site, :2])
    target = np.asarray(state.info["target_xy"])
    dist = functools.partial(lambda xy, to: np.linalg.norm(to - xy, axis=-1), to=target)
    sim_dt = env.mj_model.opt.timestep
    assert c.CONTROL_DT_S / sim_dt == pytest.approx(c.N_SUBSTEPS)
    expected = (-dist(after) / sim_dt) - (-dist(before) / sim_dt)
    scale = env.config.reward.scales.progress
    # The potentials are ~5e5 in float32: their difference carries ~0.03 of rounding.
    np.testing.assert_allclose(np.asarray(state.metrics["reward/progress"]) / scale, expected, atol=0.1)
  assert np.abs(expected).max() > 0.2  # it moves: the comparison is not of zeros


def test_progress_over_the_control_period_pays_the_speed():
  assert tars3d_mjx.make_env("walk", overrides={"reward.progress_dt": "control"}).config.reward.progress_dt == "control"
  with pytest.raises(ValueError, match=r"reward.progress_dt.*'sim'.*physics, control"):
    tars3d_mjx.make_env("walk", overrides={"reward.progress_dt": "sim"})


def _isaaclab_terms_from_raw_states(m, before, after, action, target_xy, cfg, up):
  """Every reward term of one control step, unscaled, recomputed in numpy from two raw MJX
  states [n] and the action [n, 7], following IsaacLab's `LocomotionEnv` (`_compute_intermediate_values`,
  `compute_rewards`) with this robot's frames; none of the project's reward, observation or env
  functions are used."""
  name = lambda kind, n: mujoco.mj_name2id(m, kind, n)
  joints = [name(mujoco.mjtObj.mjOBJ_JOINT, j) for j in c.ACTUATED_JOINTS]
  qadr, vadr = m.jnt_qposadr[joints], m.jnt_dofadr[joints]
  lo, hi = m.jnt_range[joints].T
  site = name(mujoco.mjtObj.mjOBJ_SITE, c.AXLE_SITE)
  leg_ids = [name(mujoco.mjtObj.mjOBJ_BODY, b) for b in c.LEG_BODIES]
  sim_dt = m.opt.timestep if cfg.reward.progress_dt == "physics" else c.CONTROL_DT_S

  def potential(data):  # IsaacLab: -|target - torso|_xy / dt
    return -np.linalg.norm(target_xy - np.asarray(data.site_xpos)[:, site, :2], axis=-1) / sim_dt

  xmat = np.asarray(after.xmat).reshape(len(action), -1, 3, 3)
  imu = xmat[:, leg_ids[0]]
  axle = imu[:, :, 1]  # the IMU leg's y axis, in the world
  fwd = np.cross(axle, [0.0, 0.0, 1.0])
  fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
  to_target = target_xy - np.asarray(after.site_xpos)[:, site, :2]
  heading_proj = np.sum(fwd[:, :2] * to_target, -1) / np.linalg.norm(to_target, axis=-1)
  if up == "axle":  # roll: the axle's horizontality
    up_proj = np.linalg.norm(axle[:, :2], axis=-1)
  else:  # walk: the mean leg axis, each leg's z sign-aligned with L1's, pointing up
    legs_z = xmat[:, leg_ids, :, 2]
    sign = np.where(np.einsum("nlk,nk->nl", legs_z, legs_z[:, 0]) >= 0, 1.0, -1.0)
    mean = np.sum(legs_z * sign[..., None], axis=1)
    mean *= np.where(mean[:, 2:3] >= 0, 1.0, -1.0)
    up_proj = mean[:, 2] / np.linalg.norm(mean, axis=-1)
  qpos, qvel = np.asarray(after.qpos), np.asarray(after.qvel)
  dof_pos_scaled = (2 * qpos[:, qadr] - hi - lo) / (hi - lo)
  dof_vel = qvel[:, vadr]
  omega_world = np.einsum("nij,nj->ni", imu, qvel[:, 3:6])
  axle_rate = np.sum(omega_world * axle, -1)
  progress = raw = potential(after) - potential(before)
  cap = cfg.reward.target_speed_m_s * c.CONTROL_DT_S / sim_dt  # the walk's speed cap, in potential units a step
  if cap > 0:
    progress = np.minimum(raw, cap)
  a = np.clip(action, -1, 1)
  return {
    "progress": progress,
    "alive": np.ones(len(a)),
    "up": np.where(up_proj > 0.93, 1.0, 0.0),
    "heading": np.where(heading_proj > 0.8, 1.0, heading_proj / 0.8),
    "actions": np.sum(a**2, -1),
    "energy": np.sum(np.abs(a * dof_vel * cfg.reward.dof_vel_scale), -1),
    "dof_at_limit": np.sum(dof_pos_scaled > 0.98, -1).astype(float),
    "joint_limit": np.sum(np.maximum(np.abs(dof_pos_scaled) - cfg.reward.joint_soft_limit, 0), -1),
    "spin": np.clip(axle_rate, -cfg.reward.spin_max_rad_s, cfg.reward.spin_max_rad_s),
    "traction": np.zeros(len(a)),  # off (scale 0) in every default: the env does not compute it
    "overspeed": np.maximum(raw - cap, 0.0) if cap > 0 else np.zeros(len(a)),
  }


@pytest.mark.parametrize("name", ["walk", "roll"])
def test_every_logged_reward_term_from_raw_states(compiled_env, name):
  """Each logged `reward/<term>` and the total, recomputed from the raw MJX states of a short
  rollout with random actions (some beyond [-1, 1]) by an independent numpy transcription."""
  env, reset, step = compiled_env(name)
  cfg = env.config
  state = reset(jax.random.split(jax.random.PRNGKey(5), NUM_ENVS))
  key = jax.random.PRNGKey(6)
  seen = {t: 0.0 for t in rewards.TERM_NAMES}
  for _ in range(6):
    key, k = jax.random.split(key)
    action = jax.random.uniform(k, (NUM_ENVS, env.action_size), minval=-1.3, maxval=1.3)
    nxt = step(state, action)
    expected = _isaaclab_terms_from_raw_states(
      env.mj_model,
      state.pipeline_state,
      nxt.pipeline_state,
      np.asarray(action),
      np.asarray(state.info["target_xy"]),
      cfg,
      up="axle" if name == "roll" else "legs",
    )
    total = np.zeros(NUM_ENVS)
    for term in rewards.TERM_NAMES:
      scaled = expected[term] * cfg.reward.scales[term]
      atol = 0.1 if term == "progress" else 1e-4  # the potentials are ~5e5 in float32
      np.testing.assert_allclose(np.asarray(nxt.metrics[f"reward/{term}"]), scaled, atol=atol, rtol=1e-4, err_msg=term)
      seen[term] = max(seen[term], float(np.abs(scaled).max()))
      total += scaled
    # A terminating step pays death_cost instead (IsaacLab); here no episode ends.
    assert not np.asarray(nxt.done).any()
    np.testing.assert_allclose(np.asarray(nxt.reward), total, atol=0.1, rtol=1e-4)
    state = nxt
  # The comparison is not of zeros: every term with a non-zero scale took a non-zero value.
  live = [t for t in rewards.TERM_NAMES if cfg.reward.scales[t] != 0 and t != "dof_at_limit"]
  assert all(seen[t] > 0 for t in live), seen


def test_the_first_step_after_an_auto_reset_starts_from_the_reset_state(compiled_env):
  """Brax's auto-reset (brax.envs.wrappers.training.AutoResetWrapper) puts back the first
  pipeline state and observation but not `info`: the first step of the next episode must pay the
  progress from the reset state and rate-limit from its targets, not from where the last episode
  ended (after a 10 s roll, a potential jump of the whole episode's distance)."""
  env, reset, step = compiled_env("roll")
  first = reset(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
  action = jnp.full((NUM_ENVS, env.action_size), 0.5, jnp.float32)  # not weak: the compiled step
  ended = step(step(first, action), action)
  # What a long episode leaves in info: a potential 0.2 m nearer the target, other targets.
  info = dict(ended.info, potential=ended.info["potential"] + 0.2 / c.PHYSICS_DT_S)
  info["joint_target"] = ended.info["joint_target"] + 0.3
  restarted = ended.replace(pipeline_state=first.pipeline_state, obs=first.obs, info=info)  # the auto-reset
  nxt = step(restarted, action)
  site = env.axle_site_id
  distance = lambda s: np.linalg.norm(
    np.asarray(s.info["target_xy"] - s.pipeline_state.site_xpos[:, site, :2]), axis=-1
  )
  progress = (distance(first) - distance(nxt)) / c.PHYSICS_DT_S
  np.testing.assert_allclose(np.asarray(nxt.metrics["reward/progress"]), progress, atol=0.1)
  assert np.all(np.abs(progress) < 50), progress  # from the stale potential it would be about -100
  moved = np.abs(np.asarray(nxt.pipeline_state.ctrl - first.pipeline_state.ctrl))
  assert np.all(moved <= np.asarray(env.task_spec.max_step) + 1e-6)  # rate-limited from the reset's targets


class _Batched:
  """A batch of envs stepped by the session's compiled reset and step, `done` forced where
  `end` says: the inner env of an auto-reset wrapper. The wrapper's own entries of `info` pass
  around the compiled step, which then sees the state it was compiled for."""

  WRAPPER_INFO = ("first_pipeline_state", "first_obs", "first_state_fields")  # Brax's and envs.wrappers.FIRST_STATE

  def __init__(self, env, reset, step):
    self.unwrapped, self._reset, self._step, self.end = env, reset, step, None

  def reset(self, rng):
    return self._reset(rng)

  def step(self, state, action):
    kept = {k: v for k, v in state.info.items() if k in self.WRAPPER_INFO}
    state = self._step(state.replace(info={k: v for k, v in state.info.items() if k not in kept}), action)
    state = state.replace(info={**state.info, **kept})
    return state if self.end is None else state.replace(done=jnp.maximum(state.done, self.end))


def test_the_auto_reset_on_the_state_fields_steps_as_brax_s_on_the_whole_state(compiled_env):
  """`envs.wrappers.AutoResetStateFields` puts back only `STATE_FIELDS` of a reset state and
  leaves the derived fields of the ended episode's last step: the episodes after the reset must
  be the ones Brax's auto-reset (the whole first `mjx.Data`) gives, to the bit, as the next
  `mjx.step` recomputes everything else. A field the env reads of its start state and
  `STATE_FIELDS` misses would make them differ (without `site_xpos` they do)."""
  from brax.envs.wrappers import training as brax_training

  from tars3d_mjx.envs import wrappers

  env, reset, step = compiled_env("roll")
  inner = _Batched(env, reset, step)
  brax_reset, lean = brax_training.AutoResetWrapper(inner), wrappers.AutoResetStateFields(inner, env.STATE_FIELDS)
  keys = jax.random.split(jax.random.PRNGKey(3), NUM_ENVS)
  states = [brax_reset.reset(keys), lean.reset(keys)]
  first_qpos = np.asarray(states[0].pipeline_state.qpos)
  assert wrappers.FIRST_STATE in states[1].info and "first_pipeline_state" not in states[1].info
  ends = jnp.array([1.0, 0.0, 1.0, 0.0])[:NUM_ENVS]
  for t in range(4):
    action = jnp.asarray(np.random.default_rng(t).uniform(-1, 1, (NUM_ENVS, env.action_size)), jnp.float32)
    inner.end = ends if t == 1 else None  # envs 0 and 2 end their episodes in the second step
    brax_s, lean_s = states = [w.step(s, action) for w, s in zip((brax_reset, lean), states)]
    if t == 1:  # the ended episodes are back at their reset state; the others moved on
      reset_envs = np.asarray(ends) > 0
      np.testing.assert_array_equal(np.asarray(lean_s.pipeline_state.qpos)[reset_envs], first_qpos[reset_envs])
      assert not np.allclose(np.asarray(lean_s.pipeline_state.qpos)[~reset_envs], first_qpos[~reset_envs])
    for name in ("obs", "reward", "done"):
      np.testing.assert_array_equal(
        np.asarray(getattr(lean_s, name)), np.asarray(getattr(brax_s, name)), err_msg=f"{name}, step {t}"
      )
    for name in env.STATE_FIELDS:
      np.testing.assert_array_equal(
        np.asarray(getattr(lean_s.pipeline_state, name)),
        np.asarray(getattr(brax_s.pipeline_state, name)),
        err_msg=f"{name}, step {t}",
      )
    for name, value in brax_s.metrics.items():
      np.testing.assert_array_equal(np.asarray(lean_s.metrics[name]), np.asarray(value), err_msg=f"{name}, step {t}")


def test_training_wraps_a_tars3d_env_with_its_auto_reset_and_brax_s_envs_with_brax_s():
  from brax import envs as brax_envs
  from brax.envs.wrappers import training as brax_training

  from tars3d_mjx import ppo_config
  from tars3d_mjx.envs import wrappers

  env = tars3d_mjx.make_env("roll")
  cfg = ppo_config.ppo_config("roll", "tiny")
  assert ppo_config.ppo_train_kwargs(cfg, env)["wrap_env_fn"] is wrappers.wrap
  assert "wrap_env_fn" not in ppo_config.ppo_train_kwargs(cfg)  # no env: Brax's
  wrapped = wrappers.wrap(env, episode_length=10)
  assert isinstance(wrapped, wrappers.AutoResetStateFields) and isinstance(wrapped.env, brax_training.EpisodeWrapper)
  ant = wrappers.wrap(brax_envs.get_environment("ant", backend="mjx"), episode_length=10)
  assert type(ant) is brax_training.AutoResetWrapper
  with pytest.raises(ValueError, match="at least one pipeline-state field"):
    wrappers.AutoResetStateFields(env, ())


_SMALL_ROBOT = """
<mujoco>
  <worldbody>
    <geom type="plane" size="1 1 0.1"/>
    <body pos="0 0 0.12">
      <freejoint/>
      <geom type="box" size="0.05 0.03 0.02" mass="0.5" contype="0" conaffinity="0"/>
      <site name="centre"/>
      <body pos="0.05 0 0">
        <joint name="hip" axis="0 1 0" damping="0.1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.01" mass="0.05" contype="0" conaffinity="0"/>
        <geom type="sphere" pos="0 0 -0.1" size="0.012"/>
      </body>
      <geom type="sphere" pos="-0.05 0 -0.09" size="0.012"/>
    </body>
  </worldbody>
  <actuator><position joint="hip" kp="2" forcerange="-0.5 0.5"/></actuator>
</mujoco>
"""


def test_reset_forward_is_mjx_forward_for_what_a_reset_state_is_read_for():
  """The reset's forward pass: MuJoCo's kinematics, contacts and actuator forces as mjx.forward
  has them, and a step from it is the step from a full forward, bit for bit."""
  from tars3d_mjx.envs import base

  mj = mujoco.MjModel.from_xml_string(_SMALL_ROBOT)
  m = base.mjx.put_model(mj, impl="jax")
  d = base.mjx.make_data(m).replace(
    qpos=jnp.array([0.01, 0.0, 0.1, 0.99, 0.0, 0.1, 0.0, 0.3]),
    qvel=jnp.array([0.2, 0.0, -0.1, 0.0, 0.5, 0.0, 1.0]),
    ctrl=jnp.array([0.6]),
  )
  lite, full = jax.jit(base.reset_forward)(m, d), jax.jit(base.mjx.forward)(m, d)
  for name in ("xpos", "xmat", "site_xpos", "actuator_force", "actuator_velocity", "cvel"):
    np.testing.assert_array_equal(np.asarray(getattr(lite, name)), np.asarray(getattr(full, name)), err_msg=name)
  assert np.asarray(full.actuator_force).any()  # the check has teeth: a force that is not zero
  for name in ("dist", "geom", "pos", "frame"):
    np.testing.assert_array_equal(
      np.asarray(getattr(lite._impl.contact, name)), np.asarray(getattr(full._impl.contact, name)), err_msg=name
    )
  assert (np.asarray(full._impl.contact.dist) < 0.05).any()  # a foot near the floor
  step = jax.jit(base.mjx.step)
  after_lite, after_full = step(m, lite), step(m, full)
  for name in ("qpos", "qvel", "qacc", "actuator_force"):
    np.testing.assert_array_equal(np.asarray(getattr(after_lite, name)), np.asarray(getattr(after_full, name)), name)


def _settled_roll_state(compiled_env, steps=30):
  env, reset, step = compiled_env("roll")
  state = reset(jax.random.split(jax.random.PRNGKey(3), NUM_ENVS))
  for i in range(steps):
    state = step(state, jnp.full((NUM_ENVS, env.action_size), 0.6 * np.sin(i / 4)))
  return env, state


def _c_data(mj_model, data):
  """C MuJoCo's `MjData` of one MJX state, ready for `mj_contactForce`.

  MuJoCo's `mj_contactForce` subtracts each contact's `adhesion` from its normal force, and
  MJX's contact has no such field: `mjx.get_data` leaves it as whatever the reallocated arena
  held (NaN at times). This model has no adhesion actuators, so every contact's is zero."""
  md = mjx.get_data(mj_model, data)
  md.contact.adhesion[:] = 0.0
  return md


def test_get_data_leaves_contact_adhesion_unset_and_mj_contact_force_reads_it(compiled_env):
  """Why `_c_data` sets the adhesion: C MuJoCo's normal force is the pyramid's sum less the
  contact's adhesion, so a NaN there gives a NaN reference even with finite rows."""
  env, state = _settled_roll_state(compiled_env)
  one = jax.tree_util.tree_map(lambda x: x[0], state.pipeline_state)
  assert "adhesion" in dir(mujoco.MjContact)
  assert "adhesion" not in [f.name for f in type(one._impl.contact).fields()]  # get_data cannot copy it
  md = _c_data(env.mj_model, one)
  rows = 2 * (env.mj_model.geom_condim.max() - 1)
  f6 = np.zeros(6)
  i = int(np.flatnonzero(md.contact.dist < 0)[0])  # a contact whose rows get_data keeps
  mujoco.mj_contactForce(env.mj_model, md, i, f6)
  a = md.contact[i].efc_address
  np.testing.assert_allclose(f6[0], md.efc_force[a : a + rows].sum())
  md.contact.adhesion[i] = np.nan
  mujoco.mj_contactForce(env.mj_model, md, i, f6)
  assert np.isnan(f6[0]) and np.isfinite(f6[1:3]).all()


def _rows_kept(data, rows):
  """Per MJX contact: whether all its constraint rows have a nonzero Jacobian (get_data keeps them)."""
  efc_j = np.asarray(data._impl.efc_J)
  return [bool((efc_j[a : a + rows] != 0).any(axis=1).all()) for a in np.asarray(data._impl.contact.efc_address)]


def test_contact_forces_decode_the_pyramid_as_mujoco_does(compiled_env):
  """`contact_forces` of MJX's data equals C MuJoCo's `mj_contactForce` on the same data
  (mjx.get_data), contact by contact; MJX's candidate contacts out of reach carry nothing.

  MJX's constraint rows of a contact are active where its distance is below zero, while
  `get_data` copies every contact at a distance of zero or below and drops the constraint rows
  whose Jacobian is zero, then renumbers the kept contacts' `efc_address`. A contact at exactly
  zero keeps a renumbered address that points at other rows (or past them), so C MuJoCo's force
  for it is not a reference: it is checked to carry no force in MJX instead. `_c_data` sets the
  contacts' adhesion, which `get_data` cannot copy."""
  from tars3d_mjx.envs.base import contact_forces

  env, state = _settled_roll_state(compiled_env)
  one = jax.tree_util.tree_map(lambda x: x[0], state.pipeline_state)
  normal, tangential = map(np.asarray, jax.jit(contact_forces)(one))
  md = _c_data(env.mj_model, one)
  assert md.ncon >= 1
  f6 = np.zeros(6)
  contact = one._impl.contact
  geom, pos, dist = np.asarray(contact.geom), np.asarray(contact.pos), np.asarray(contact.dist)
  rows = 2 * (env.mj_model.geom_condim.max() - 1)  # the pyramid's edges
  kept = _rows_kept(one, rows)
  address = np.asarray(contact.efc_address)
  # get_data copies MJX's contacts at a distance of zero or below, in their order: C MuJoCo's
  # contact i is MJX's copied[i] (matching by position could pick a twin at the same point).
  copied = np.flatnonzero(dist <= 0)
  assert len(copied) == md.ncon
  compared = 0
  for i, k in enumerate(copied):
    np.testing.assert_allclose(md.contact[i].pos, pos[k], atol=1e-6)
    np.testing.assert_array_equal(md.contact[i].geom, geom[k])
    if not kept[k]:  # inactive in MJX (a distance of exactly zero): nothing to decode
      assert dist[k] >= 0 and normal[k] == tangential[k] == 0.0
      continue
    mujoco.mj_contactForce(env.mj_model, md, i, f6)
    seen = (
      f"contact {i} (MJX {k}): C force {f6[:3]}, efc_address {md.contact[i].efc_address} of {md.nefc} rows; "
      f"MJX distances {dist}, efc_address {address}"
    )
    np.testing.assert_allclose(normal[k], f6[0], rtol=1e-4, atol=1e-5, err_msg=seen)
    np.testing.assert_allclose(tangential[k], np.hypot(f6[1], f6[2]), rtol=1e-4, atol=1e-5, err_msg=seen)
    compared += 1
  assert compared >= 1
  assert normal.sum() > 0.5 * env._weight_n  # it stands on those contacts
  idle = [k for k in range(len(geom)) if k not in copied]
  np.testing.assert_array_equal(normal[idle], 0.0)


def test_the_contact_check_skips_only_a_contact_get_data_cannot_copy(compiled_env):
  """The edge case the check above steps around, built by hand: one of the settled contacts
  moved to a distance of exactly zero (inactive in MJX: zero Jacobian rows, no force). C MuJoCo
  then decodes that contact from rows that are not its own, and the other contacts as before."""
  env, state = _settled_roll_state(compiled_env)
  one = jax.tree_util.tree_map(lambda x: x[0], state.pipeline_state)
  contact = one._impl.contact
  active = np.flatnonzero(np.asarray(contact.dist) < 0)
  assert len(active) >= 2
  rows = 2 * (env.mj_model.geom_condim.max() - 1)
  first, last = active[0], active[-1]
  a = int(contact.efc_address[last])
  impl = one._impl.replace(
    contact=contact.replace(dist=contact.dist.at[last].set(0.0)),
    efc_J=one._impl.efc_J.at[a : a + rows].set(0.0),
    efc_force=one._impl.efc_force.at[a : a + rows].set(0.0),
  )
  before, after = _c_data(env.mj_model, one), _c_data(env.mj_model, one.replace(_impl=impl))
  assert after.ncon == before.ncon and after.nefc == before.nefc - rows
  # get_data copies the contacts at a distance of zero or below in MJX's order.
  copied = np.flatnonzero(np.asarray(contact.dist) <= 0)
  dropped = int(np.flatnonzero(copied == last)[0])
  f_before, f_after = np.zeros(6), np.zeros(6)
  kept = _rows_kept(one, rows)
  for i, k in enumerate(copied):
    if i == dropped or not kept[k]:  # not kept: a contact already at exactly zero (the check above)
      continue
    mujoco.mj_contactForce(env.mj_model, before, i, f_before)
    mujoco.mj_contactForce(env.mj_model, after, i, f_after)
    np.testing.assert_allclose(f_after, f_before, err_msg=f"contact {k} (distances {np.asarray(contact.dist)})")
  address = after.contact[dropped].efc_address
  own = [after.contact[i].efc_address for i in range(after.ncon) if i != dropped]
  assert first != last and (address in own or address + rows > after.nefc or address == -1)


# One roll env with both cost terms on, compiled once for the two tests that read them.
COSTED = {
  "reward.scales.traction": -2.0,
  "reward.traction_margin": 0.3,
  "reward.target_speed_m_s": 0.05,
  "reward.scales.overspeed": -1.5,
}


@functools.lru_cache(maxsize=None)
def _costed_roll():
  env = tars3d_mjx.make_env("roll", COSTED)
  return env, jax.jit(jax.vmap(env.step))


@pytest.mark.xdist_group("costed_roll")
def test_overspeed_cost_in_the_env_is_the_progress_past_the_cruise_speed(compiled_env):
  """With reward.scales.overspeed set, the step logs scale x the potential's gain past
  reward.target_speed_m_s, where progress itself stops; the rest of the reward is the default
  env's but for the traction cost. Without a cruise speed the scale is refused."""
  default, _, default_step = compiled_env("roll")
  _, settled = _settled_roll_state(compiled_env)
  env, step = _costed_roll()
  action = jnp.full(
    (NUM_ENVS, env.action_size), np.float32(0.3)
  )  # not weak-typed, as the settling steps: no second program of the default step
  nxt, ref = step(settled, action), default_step(settled, action)
  potential_dt = c.PHYSICS_DT_S if default.config.reward.progress_dt == "physics" else c.CONTROL_DT_S
  cap = COSTED["reward.target_speed_m_s"] * c.CONTROL_DT_S / potential_dt
  gain = np.asarray(ref.metrics["reward/progress"])  # the default's progress: uncapped, scale 1
  assert default.config.reward.scales.progress == 1.0 and (gain > cap).any()
  excess = np.maximum(gain - cap, 0.0)
  np.testing.assert_allclose(nxt.metrics["reward/overspeed"], -1.5 * excess, rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(nxt.metrics["reward/progress"], np.minimum(gain, cap), rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(
    nxt.reward, np.asarray(ref.reward) - 2.5 * excess + np.asarray(nxt.metrics["reward/traction"]), rtol=1e-5, atol=1e-4
  )
  with pytest.raises(ValueError, match=r"reward.scales.overspeed = -1.0 costs the progress past"):
    tars3d_mjx.make_env("roll", {"reward.scales.overspeed": -1.0})


def test_traction_excess_counts_only_the_force_past_the_margin():
  normal = jnp.array([[2.0, 1.0, 0.0], [1.0, 1.0, 1.0]])
  tangential = jnp.array([[1.5, 0.2, 0.0], [0.5, 0.6, 0.1]])
  np.testing.assert_allclose(rewards.traction_excess(normal, tangential, 0.5), [0.5, 0.1], atol=1e-6)
  np.testing.assert_allclose(rewards.traction_excess(normal, tangential, 0.0), [1.7, 1.2], atol=1e-6)


@pytest.mark.xdist_group("costed_roll")
def test_traction_cost_in_the_env_is_the_excess_in_body_weights(compiled_env):
  """With reward.scales.traction set, the step logs scale x the excess past
  reward.traction_margin of the contacts it ends on, over the robot's weight; a positive
  scale (paying for traction) and a negative margin are refused."""
  from tars3d_mjx.envs.base import contact_forces

  _, settled = _settled_roll_state(compiled_env)
  env, step = _costed_roll()
  nxt = step(settled, jnp.full((NUM_ENVS, env.action_size), np.float32(0.3)))  # the overspeed test's types: one program
  nxt = jax.tree_util.tree_map(lambda x: x[0], nxt)
  normal, tangential = contact_forces(nxt.pipeline_state)
  excess = float(rewards.traction_excess(normal, tangential, 0.3)) / (0.99 * 9.81)
  assert excess > 0
  np.testing.assert_allclose(float(nxt.metrics["reward/traction"]), -2.0 * excess, rtol=2e-3)
  with pytest.raises(ValueError, match=r"reward.scales.traction = 1.0 would pay for the traction cost"):
    tars3d_mjx.make_env("roll", {"reward.scales.traction": 1.0})
  with pytest.raises(ValueError, match=r"reward.traction_margin = -0.1 must be >= 0"):
    tars3d_mjx.make_env("roll", {"reward.traction_margin": -0.1})
