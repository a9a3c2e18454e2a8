"""The TARS3D robot env on Brax's `Env` interface, with MJX (JAX implementation) physics.

Tasks subclass `Tars3dEnv` and change only what differs: the default config (reward scales,
locked joints, pose), `_up_projection` (what "upright" means) and the scene; a task with a
command (`transform`) also adds observation fields, reward terms and per-episode state through
the hooks `_command_*`, `_reward_terms` and `_terminated`.

Episodes restart through an auto-reset (`envs/wrappers.py`: Brax's, on the fields of
`STATE_FIELDS`), which puts back the first `pipeline_state` and observation but not `info`. A
step therefore takes what it carries over from the previous step (the progress potential, the
last joint targets, the latency queue, the start position) from the state it starts from
wherever that state is a fresh reset (`pipeline_state.time == 0`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import ml_collections
import mujoco
import numpy as np

from tars3d_mjx import compat

mjx = compat.import_mjx()  # before Brax, which imports it too

from brax.envs.base import Env, State  # noqa: E402

from tars3d_mjx import actions as actions_lib  # noqa: E402
from tars3d_mjx import constants as c  # noqa: E402
from tars3d_mjx import heightfield, randomize, rewards  # noqa: E402
from tars3d_mjx import model as robot_model  # noqa: E402
from tars3d_mjx import observation as obs_lib  # noqa: E402
from tars3d_mjx import spec as spec_lib  # noqa: E402
from tars3d_mjx.config import apply_overrides  # noqa: E402


def contact_forces(data):
  """(normal [contacts], |tangential| [contacts]) of each contact's force in its own
  frame, as `mujoco.mj_contactForce` decodes it from the solver's pyramidal rows: condim 3, a
  pair of opposing edges per friction direction (the robot's every geom). One env's data (vmap
  it for a batch). MJX keeps every candidate contact; one out of reach has no force."""
  address, efc_force, friction = compat.mjx_contact_solution(data)
  pyramid = efc_force[address[:, None] + jnp.arange(4)]  # [contacts, 4]
  mu = friction[:, :2]
  tangential = jnp.stack([pyramid[..., 0] - pyramid[..., 1], pyramid[..., 2] - pyramid[..., 3]], axis=-1) * mu
  return pyramid.sum(axis=-1), jnp.linalg.norm(tangential, axis=-1)


def default_config() -> ml_collections.ConfigDict:
  """Config shared by all tasks; a fresh ConfigDict each call.

  The reward and observation follow IsaacLab's `LocomotionEnv` with its Ant weights (alive 0.5,
  up 0.1, heading 0.5, actions 0.005, energy 0.05, death -2, dof_vel_scale 0.2), the paper's
  setup. Where this env knowingly differs from IsaacLab, and why:

  - Actions are joint position targets for the servos (the robot's Dynamixels take positions),
    not IsaacLab's torques (action x gear). The `actions` and `energy` costs keep IsaacLab's
    formulas on these actions, so they are costs on target size and on target x joint velocity,
    not on effort; `evaluate` reports the mechanical cost of transport from actuator forces.
  - `obs.angular_velocity_scale` is 0.25, IsaacLab's Humanoid value (its Ant uses 1.0): the
    robot turns about its axle at up to ~10 rad/s when rolling, far faster than Ant's torso.
  - Termination: IsaacLab ends an Ant episode when the torso is below 0.31 m. Here an episode
    ends when the axle is below `termination.min_axle_height_m`, tilts past
    `termination.max_axle_tilt_deg`, or (walk) the mean leg axis tilts past
    acos(`termination.min_up_proj`), plus a non-finite state; `death_cost` replaces the reward
    on that step as in IsaacLab.
  - "Up" is IsaacLab's torso z-projection for Ant. For walk it is the sign-aligned mean leg
    axis (the compass walker's hip bisector); for roll, whose legs turn about the axle by
    design, it is the axle's horizontality (the roll env's up projection).
  - Progress: IsaacLab's potential divided by its physics step (`reward.progress_dt` =
    "physics", (substeps x speed) a step); "control" pays the speed itself, 5x less against
    alive, up and heading.
  - The paper's terms `joint_limit` and `spin` (roll's angular-velocity reward) are additions.
  """
  return ml_collections.ConfigDict(
    {
      "scene": "flat",
      "episode_length": 1000,  # control steps: 10 s at 100 Hz
      "physics": {
        # MuJoCo integrator: euler (default: cheaper per step in MJX) or implicitfast (damping-stable,
        # the MJCF's; runs saved before this default changed keep the implicitfast they trained with).
        "integrator": c.MJX_INTEGRATOR,
        # Newton iterations per physics step, from the warm start (MuJoCo's opt.iterations).
        "solver_iterations": c.MJX_SOLVER_ITERATIONS,
        # MJX keeps only this many deepest foot contacts per step (see constants).
        "max_contact_points": c.MAX_CONTACT_POINTS,
        # On the heightfield (scene terrain): the plates as spheres (default, ~10x cheaper in MJX)
        # or as the convex meshes the flat floor uses (constants.TERRAIN_FEET).
        "terrain_feet": c.TERRAIN_FEET[0],
        # Of each row of terrain spheres, this many collide (constants.TERRAIN_FOOT_SPHERE_CHOICES).
        "terrain_foot_spheres": c.TERRAIN_FOOT_SPHERES_PER_ROW,
        # How MJX collides those spheres with the heightfield: the triangle under each sphere in
        # closed form (one contact), or MJX's prism collider (tars3d_mjx/heightfield.py).
        "heightfield_collider": heightfield.COLLIDERS[0],
      },
      "task": {
        "heading_offset_deg": 0.0,  # target direction relative to the start heading
        "target_distance_m": 1000.0,  # IsaacLab's far target
        "initial_hips_rad": tuple(c.STAND_HIPS_RAD),
        # Hips held at fixed targets (the servo holds position, as on the robot): a tuple of
        # (hip index, angle rad). The roll task locks both outer hips at 90 deg.
        "locked_hips": (),
      },
      "reward": {
        "scales": {
          "progress": 1.0,
          "alive": 0.5,
          "up": 0.1,
          "heading": 0.5,
          "actions": -0.005,
          "energy": -0.05,
          "dof_at_limit": -1.0,
          "joint_limit": 0.0,
          "spin": 0.0,
          # Cost of the tangential contact force past reward.traction_margin x the normal force,
          # in body weights (rewards.traction_excess): 0 (off) in every task's default.
          "traction": 0.0,
          # Cost of the progress past reward.target_speed_m_s, in the progress term's units
          # (rewards._cost_overspeed): 0 (off) in every task's default.
          "overspeed": 0.0,
        },
        "death_cost": -2.0,
        # The friction coefficient whose cone the traction cost holds a gait inside: 0.5, the
        # slippery edge of the randomized floor (a gait that needs no more grips that floor too).
        "traction_margin": 0.5,
        "dof_vel_scale": 0.2,
        "joint_soft_limit": 0.95,  # scaled units: the paper's joint-limit penalty starts here
        "spin_max_rad_s": 10.0,
        # 0: off, IsaacLab's progress. > 0: progress counts only up to this speed (m/s).
        "target_speed_m_s": 0.0,
        # What the potential is divided by (rewards.potential): "physics", IsaacLab's sim.dt, so
        # progress pays (substeps x speed); "control", the control period, so it pays the speed.
        "progress_dt": "physics",
      },
      "obs": {
        "angular_velocity_scale": 0.25,
        # Earlier observations the policy also sees, newest first (observation.stack_history): a
        # history lets it tell what one reading cannot, such as how the floor answered its last
        # actions (slip) or how late the servos follow. 0: the current observation alone.
        "history_steps": 0,
      },
      "termination": {
        "min_axle_height_m": 0.08,  # below: lying down
        "max_axle_tilt_deg": 35.0,  # beyond: tipped over sideways
        # Below: the mean leg axis tilted past 60 deg, i.e. the walker went over its feet. Without
        # it a `walk` policy can score its progress by rolling end over end (about 1 m/s, legs
        # passing through horizontal), which the axle height and tilt never catch.
        # The roll task, which turns about the axle by design, sets it to 0 (off).
        "min_up_proj": 0.5,
      },
      "noise": {
        "init_joint_rad": 0.05,  # uniform +- on hips at reset
        "init_slide_m": 0.003,
        "init_vel": 0.05,  # uniform +- on all velocities
        "init_yaw_rad": 0.0,
      },
      "terrain": {"amplitude_m": 0.01, "seed": 0},
      # Domain randomization (tars3d_mjx.randomize): off here; the full training config turns the
      # robust profile on (ppo_config.ROBUST_SIZES). privileged_critic: the value function also
      # sees the clean observation and the drawn physics.
      "randomize": randomize.default_config(enabled=False),
    }
  )


class Kinematics(NamedTuple):
  """Heading-frame quantities of the robot from one state (a pytree: batched under vmap)."""

  centre: jax.Array  # [3] world position of the axle's midpoint (m)
  frame: jax.Array  # [3, 3] rows: heading-frame axes (forward, axle, up) in world coordinates
  axle: jax.Array  # [3] the axle direction (world)
  forward: jax.Array  # [3] the forward direction, horizontal (world)
  lin_vel_b: jax.Array  # [3] the axle's velocity in the heading frame (m/s)
  ang_vel_b: jax.Array  # [3] angular velocity in the heading frame (rad/s); [1] turns about the axle
  yaw: jax.Array  # heading (rad)
  roll: jax.Array  # tilt of the axle out of horizontal (rad)
  pitch: jax.Array  # turn of the IMU leg about the axle (rad)
  legs_z: jax.Array  # [4, 3] each leg's long axis (world)


def _with_collider(fn, collider: str):
  """`fn(model, data)` traced with MJX colliding heightfield spheres by `collider` (see
  tars3d_mjx/heightfield.py); `fn` itself for MJX's own collider."""
  if collider == "mjx":
    return fn

  def traced(model, data):
    with heightfield.sphere_collider(collider):
      return fn(model, data)

  return traced


def reset_forward(model, data):
  """What `mjx.forward` computes that a reset state is read for: the kinematics (the observation
  and the potential), the contacts (the gait classifier's first sample) and the actuator forces
  (the mechanical power), without the constraint solve and the accelerations. Nothing reads those
  of a reset state, and `mjx.step` recomputes every derived field from qpos, qvel, ctrl and the
  warm start, so an episode steps exactly as after a full forward; the reset program compiles in
  about 60 % of the time (on a CPU, where compilation dominates a test or a short run)."""
  data = mjx.kinematics(model, data)
  data = mjx.com_pos(model, data)
  data = mjx.tendon(model, data)
  data = mjx.collision(model, data)
  data = mjx.transmission(model, data)
  data = mjx.fwd_velocity(model, data)
  return mjx.fwd_actuation(model, data)


def k_episode_command(rng):
  """The key of a commanded task's per-episode draws: folded from the reset key, so that the
  other draws of `reset` stay what they are without a command."""
  return jax.random.fold_in(rng, 2)


INTEGRATORS = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST, "euler": mujoco.mjtIntegrator.mjINT_EULER}

# mjx.Data fields that carry the simulation from one step to the next, plus those the env reads
# of the state a step starts from (the auto-reset of `envs/wrappers.py` restores these alone).
_STATE_FIELDS = ("qpos", "qvel", "act", "ctrl", "qacc_warmstart", "time", "xpos", "xmat", "site_xpos")


class Tars3dEnv(Env):
  """TARS3D walking toward a far target (the base task; `walk` uses it as is)."""

  UP_KIND = "legs"  # what up_proj measures; the robot runtime computes the same
  REWARD_TERMS = rewards.TERM_NAMES  # logged as reward/<term>
  OWN_SPEED_CAP = False  # True: the task caps progress at its own commanded speeds, not the config's
  STATE_FIELDS = _STATE_FIELDS  # what a step reads of the state it starts from

  def __init__(self, config: ml_collections.ConfigDict | None = None, overrides=None):
    config = config or self.default_config()
    self._config = apply_overrides(config, overrides, what=f"{type(self).__name__} config")
    cfg = self._config
    robot_model.check_choice("scene", cfg.scene, robot_model.SCENES)
    self._mj_model = robot_model.load_model(
      cfg.scene,
      cfg.terrain.amplitude_m,
      cfg.terrain.seed,
      cfg.physics.terrain_feet,
      cfg.physics.terrain_foot_spheres,
    )
    robot_model.check_choice("physics.integrator", cfg.physics.integrator, tuple(INTEGRATORS))
    self._mj_model.opt.integrator = INTEGRATORS[cfg.physics.integrator]
    robot_model.set_solver(self._mj_model, cfg.physics.solver_iterations, cfg.physics.max_contact_points)
    # MJX's default device is jax.devices()[0], the first device of the whole job: in a multi-host
    # run that is process 0's, which other processes cannot use. Each process takes its own.
    self._mjx_model = mjx.put_model(self._mj_model, impl="jax", device=jax.local_devices()[0])
    # `sys`: the model the env steps, read when the env is traced. Brax's domain-randomization
    # wrapper swaps it for each env's drawn model inside its vmap; nothing else changes it.
    self.sys = self._mjx_model
    # MuJoCo's step and the reset's forward as jitted functions of one identity: JAX traces each once per
    # argument shape and reuses the jaxpr in every program that calls it (training epoch, env
    # reset, evaluation), where a fresh closure per call would be traced again in each (seconds
    # of Python a trace on start-up).
    robot_model.check_choice("physics.heightfield_collider", cfg.physics.heightfield_collider, heightfield.COLLIDERS)
    self._collider = cfg.physics.heightfield_collider if cfg.scene == "terrain" else "mjx"
    self._mjx_step = jax.jit(_with_collider(mjx.step, self._collider))
    self._mjx_reset_forward = jax.jit(_with_collider(reset_forward, self._collider))
    self._randomized = bool(cfg.randomize.enabled)
    self._history_steps = obs_lib.check_history_steps(cfg.obs.history_steps)
    randomize.check_config(cfg.randomize)
    # The env's own draw ranges, also read when traced (a robustness case swaps them).
    self.draws = randomize.env_draws(cfg.randomize, c.CONTROL_DT_S)
    self._n_substeps = c.N_SUBSTEPS
    self._dt = c.CONTROL_DT_S
    robot_model.check_choice("reward.progress_dt", cfg.reward.progress_dt, rewards.PROGRESS_DT)
    rewards.check_scales(cfg.reward.scales)
    self._potential_dt = c.PHYSICS_DT_S if cfg.reward.progress_dt == "physics" else c.CONTROL_DT_S
    m = self._mj_model
    if cfg.reward.scales.overspeed and cfg.reward.target_speed_m_s <= 0 and not self.OWN_SPEED_CAP:
      raise ValueError(
        f"reward.scales.overspeed = {cfg.reward.scales.overspeed} costs the progress past "
        f"reward.target_speed_m_s, which is {cfg.reward.target_speed_m_s} (no cruise speed): set both, "
        "e.g. reward.target_speed_m_s=0.62 reward.scales.overspeed=-1.0"
      )
    if cfg.reward.traction_margin < 0:
      raise ValueError(f"reward.traction_margin = {cfg.reward.traction_margin} must be >= 0 (a friction coefficient)")
    if cfg.reward.scales.traction and m.opt.cone != mujoco.mjtCone.mjCONE_PYRAMIDAL:
      raise ValueError("reward.scales.traction reads pyramidal contact forces; the model's cone is elliptic")
    self._weight_n = float(m.body_mass.sum() * np.linalg.norm(m.opt.gravity))
    name2id = lambda kind, name: mujoco.mj_name2id(m, kind, name)
    self._leg_ids = np.array([name2id(mujoco.mjtObj.mjOBJ_BODY, b) for b in c.LEG_BODIES])
    self._axle_site = name2id(mujoco.mjtObj.mjOBJ_SITE, c.AXLE_SITE)
    joints = [name2id(mujoco.mjtObj.mjOBJ_JOINT, j) for j in c.ACTUATED_JOINTS]
    self._qpos_idx = jnp.array([m.jnt_qposadr[j] for j in joints])
    self._qvel_idx = jnp.array([m.jnt_dofadr[j] for j in joints])
    lower, upper = m.jnt_range[joints].T
    self._lower, self._upper = jnp.asarray(lower), jnp.asarray(upper)
    ctrl = np.array([m.actuator_ctrlrange[name2id(mujoco.mjtObj.mjOBJ_ACTUATOR, j)] for j in c.ACTUATED_JOINTS])
    self._ctrl_lo, self._ctrl_hi = jnp.asarray(ctrl[:, 0]), jnp.asarray(ctrl[:, 1])
    n_hips = len(c.HIP_JOINTS)
    speed = np.array([c.SERVO_NO_LOAD_SPEED_RAD_S] * n_hips + [c.SHANK_SPEED_M_S] * len(c.SLIDE_JOINTS))
    self._max_step = jnp.asarray(speed * self._dt)  # rate limit per control step
    locked = np.zeros(len(c.ACTUATED_JOINTS), bool)
    locked_value = np.zeros(len(c.ACTUATED_JOINTS))
    for index, angle in cfg.task.locked_hips:
      if not 0 <= int(index) < n_hips:
        raise ValueError(f"locked hip index {index} out of range; valid: 0..{n_hips - 1} ({', '.join(c.HIP_JOINTS)})")
      locked[int(index)], locked_value[int(index)] = True, angle
    self._locked, self._locked_value = jnp.asarray(locked), jnp.asarray(locked_value)
    hips = np.asarray(cfg.task.initial_hips_rad, float)
    hips = np.where(locked[:n_hips], locked_value[:n_hips], hips)
    self._init_joints = jnp.asarray(np.concatenate([hips, np.zeros(len(c.SLIDE_JOINTS))]))
    self._init_qpos = jnp.asarray(m.qpos0).at[self._qpos_idx].set(self._init_joints)
    self._spawn_z = c.ARC_RADIUS_M + c.INITIAL_DROP_M
    if cfg.scene == "terrain":
      self._spawn_z += cfg.terrain.amplitude_m
    heading = math.radians(cfg.task.heading_offset_deg)
    self._target_dir = jnp.array([math.cos(heading), math.sin(heading)])

  # ------------------------------------------------------------------ config & sizes
  @classmethod
  def default_config(cls) -> ml_collections.ConfigDict:
    return default_config()

  @property
  def config(self) -> ml_collections.ConfigDict:
    return self._config

  @property
  def mj_model(self) -> mujoco.MjModel:
    return self._mj_model

  @property
  def heightfield_collider(self) -> str:
    """How this env's MJX programs collide the foot spheres with the ground: "mjx" on the plane."""
    return self._collider

  @property
  def mjx_model(self):
    """The nominal MJX model (`sys` is the one being stepped)."""
    return self._mjx_model

  @property
  def dt(self) -> float:
    return self._dt

  @property
  def n_substeps(self) -> int:
    return self._n_substeps

  @property
  def privileged_critic(self) -> bool:
    """Whether observations are {"state": what the robot measures, "privileged_state": that
    without noise plus the drawn physics} for an asymmetric actor-critic."""
    return self._randomized and bool(self._config.randomize.privileged_critic)

  @property
  def observation_layout(self) -> tuple:
    """(name, size) of each field of the policy's observation: observation.OBS_LAYOUT, and a
    commanded task's command fields after it."""
    return obs_lib.OBS_LAYOUT

  @property
  def observation_history_steps(self) -> int:
    """Earlier frames (`observation_layout` each) the policy's observation ends with."""
    return self._history_steps

  @property
  def observation_frame_size(self) -> int:
    """The size of one frame of the policy's observation: the fields of `observation_layout`."""
    return sum(size for _, size in self.observation_layout)

  @property
  def observation_size(self):
    size = self.policy_observation_size
    if self.privileged_critic:
      return {"state": (size,), "privileged_state": (self.observation_frame_size + randomize.PRIVILEGED_SIZE,)}
    return size

  @property
  def policy_observation_size(self) -> int:
    """The size of what the policy sees (the robot's measurements, with their history), whatever
    the critic sees."""
    return self.observation_frame_size * (self._history_steps + 1)

  @staticmethod
  def policy_obs(obs):
    """The policy's part of an observation: `obs["state"]` of a privileged one, else `obs`."""
    return obs["state"] if isinstance(obs, dict) else obs

  def randomization_fn(self):
    """Brax `ppo.train`'s `randomization_fn` for this env's `randomize` config, or None."""
    return randomize.model_fn(self._config.randomize, self._mj_model) if self._randomized else None

  @property
  def action_size(self) -> int:
    return len(c.ACTUATED_JOINTS)

  @property
  def backend(self) -> str:
    return "mjx"

  @property
  def task_spec(self) -> spec_lib.TaskSpec:
    """The task facts and action mapping an exported policy and the robot runtime need."""
    cfg = self._config
    return spec_lib.TaskSpec(
      joint_names=tuple(c.ACTUATED_JOINTS),
      ctrl_low=np.asarray(self._ctrl_lo),
      ctrl_high=np.asarray(self._ctrl_hi),
      max_step=np.asarray(self._max_step),
      locked_mask=np.asarray(self._locked),
      locked_value=np.asarray(self._locked_value),
      up_kind=self.UP_KIND,
      target_dir=np.asarray(self._target_dir),
      target_distance_m=float(cfg.task.target_distance_m),
      angular_velocity_scale=float(cfg.obs.angular_velocity_scale),
      dof_vel_scale=float(cfg.reward.dof_vel_scale),
      control_dt_s=float(self._dt),
      obs_history_steps=self._history_steps,
    )

  # ------------------------------------------------------------------ ids and poses, by name
  @property
  def axle_site_id(self) -> int:
    """The axle-centre site: `data.site_xpos[env.axle_site_id]` is the robot's position."""
    return self._axle_site

  @property
  def leg_body_ids(self) -> np.ndarray:
    """Body ids of L1..L4 (L1, the IMU leg, is the floating base)."""
    return self._leg_ids

  @property
  def qpos_index(self) -> jax.Array:
    """qpos addresses of the actuated joints, in action order."""
    return self._qpos_idx

  @property
  def qvel_index(self) -> jax.Array:
    """qvel addresses of the actuated joints, in action order."""
    return self._qvel_idx

  @property
  def init_joints(self) -> np.ndarray:
    """The nominal starting joint positions [7] (locked hips at their lock)."""
    return np.asarray(self._init_joints)

  @property
  def init_qpos(self) -> np.ndarray:
    return np.asarray(self._init_qpos)

  def kinematics(self, data) -> Kinematics:
    """Heading-frame quantities of the axle from one `mjx.Data` (unbatched): centre, frame,
    axle, forward, lin_vel_b, ang_vel_b, yaw, roll, pitch, legs_z [4, 3]."""
    return self._kinematics(data)

  def fallen(self, kin) -> jax.Array:
    """Whether the termination rules end the episode, from `kinematics(data)`."""
    return self._fallen(kin)

  def mechanical_power(self, data) -> jax.Array:
    """The actuators' mechanical power sum |tau . qdot| (W) of `data` (batched or not)."""
    n = len(c.ACTUATED_JOINTS)  # the actuators come in the actuated joints' order
    return jnp.abs(data.actuator_force[..., :n] * data.qvel[..., self._qvel_idx]).sum(-1)

  # ------------------------------------------------------------------ actions
  def action_to_target(self, action, prev_target):
    """Joint targets [.., 7] from actions in [-1, 1]: mapped to the ranges, locked hips held,
    then rate-limited from `prev_target` to the servo (hips) and shank (slides) speeds."""
    return actions_lib.action_to_target(
      jnp, action, prev_target, self._ctrl_lo, self._ctrl_hi, self._locked, self._locked_value, self._max_step
    )

  # ------------------------------------------------------------------ kinematics
  def _kinematics(self, data, imu_bias=None):
    """Heading-frame quantities of the axle from one `mjx.Data` (unbatched); with `imu_bias` [5]
    (gyro offset [3], mounting tilt [2]), as that IMU measures them: every leg's orientation
    turned with the tilted board's (`randomize.tilt_rotation`), the body rates offset."""
    rot = data.xmat[self._leg_ids[0]]  # IMU leg
    legs = data.xmat[self._leg_ids]
    body_rate = data.qvel[3:6]  # a free joint's angular velocity is in its body frame
    if imu_bias is not None:
      measured = rot @ randomize.tilt_rotation(jnp, imu_bias[3:5])
      legs = jnp.einsum("ij,ljk->lik", measured @ rot.T, legs)
      rot, body_rate = measured, body_rate + imu_bias[:3]
    frame, axle, forward = obs_lib.heading_frame(jnp, rot)
    yaw, roll, pitch = obs_lib.frame_angles(jnp, rot, frame)
    centre = data.site_xpos[self._axle_site]
    omega = rot @ body_rate
    lin_vel = data.qvel[0:3] + jnp.cross(omega, centre - data.xpos[self._leg_ids[0]])
    return Kinematics(
      centre=centre,
      frame=frame,
      axle=axle,
      forward=forward,
      lin_vel_b=frame @ lin_vel,
      ang_vel_b=frame @ omega,
      yaw=yaw,
      roll=roll,
      pitch=pitch,
      legs_z=legs[:, :, 2],
    )

  def _up_projection(self, kin):
    return obs_lib.up_projection_legs(jnp, kin.legs_z)  # UP_KIND "legs"

  def _fallen(self, kin):
    t = self._config.termination
    low = kin.centre[2] < t.min_axle_height_m + self._ground_offset()
    tipped = jnp.abs(kin.roll) > math.radians(t.max_axle_tilt_deg)
    over = self._up_projection(kin) < t.min_up_proj
    return low | tipped | over

  def _initial_joints(self, rng) -> jax.Array:
    """The episode's starting joint positions [7] before the reset noise (`rng`: the key of
    `_command_reset`, so a commanded task can start in its first mode's pose)."""
    return self._init_joints

  def _terminated(self, kin, data, info) -> jax.Array:
    """Whether this step ends the episode (the termination rules; a task may add to them)."""
    return self._fallen(kin)

  # ------------------------------------------------------------------ hooks of commanded tasks
  def _command_reset(self, rng) -> dict:
    """A commanded task's per-episode state, added to `info` at reset (none here)."""
    return {}

  def _command_step(self, info: dict, fresh) -> dict:
    """`info` with the command advanced by one control step (`fresh`: the episode starts here)."""
    return info

  def _command_obs(self, info):
    """The observation's command fields [COMMAND_SIZE], or None for a task without a command."""
    return None

  def _traction_excess(self, data):
    """rewards.traction_excess of the last physics step's contacts, in body weights."""
    normal, tangential = contact_forces(data)
    return rewards.traction_excess(normal, tangential, self._config.reward.traction_margin) / self._weight_n

  def _reward_terms(self, inputs: dict, data, kin, info) -> tuple[dict, dict]:
    """(unscaled reward terms, info) from the inputs of `rewards.terms`; a task may reweigh
    them, add its own and update its state in info."""
    return rewards.terms(**inputs), info

  def _ground_offset(self) -> float:
    # On rough ground the axle may sit up to one amplitude lower than on the flat.
    return -self._config.terrain.amplitude_m if self._config.scene == "terrain" else 0.0

  # ------------------------------------------------------------------ reset / step
  def _spawn_xy(self, rng):
    if self._config.scene != "terrain":
      return jnp.zeros(2)
    half = c.TERRAIN_SIZE_M / 2 - c.TERRAIN_SPAWN_MARGIN_M
    return jax.random.uniform(rng, (2,), minval=-half, maxval=half)

  def reset(self, rng: jax.Array) -> State:
    cfg = self._config
    k_xy, k_q, k_v, k_yaw = jax.random.split(rng, 4)
    n_hips = len(c.HIP_JOINTS)
    span = jnp.array([cfg.noise.init_joint_rad] * n_hips + [cfg.noise.init_slide_m] * len(c.SLIDE_JOINTS))
    joints = self._initial_joints(k_episode_command(rng)) + jax.random.uniform(
      k_q, span.shape, minval=-span, maxval=span
    )
    joints = jnp.where(self._locked, self._locked_value, jnp.clip(joints, self._lower, self._upper))
    yaw = jax.random.uniform(k_yaw, (), minval=-1.0, maxval=1.0) * cfg.noise.init_yaw_rad
    quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
    spawn = self._spawn_xy(k_xy)
    y1 = sum(c.LEG_PITCH_M) / 2  # L1 sits left of the axle centre
    root = jnp.array([spawn[0] - y1 * -jnp.sin(yaw), spawn[1] + y1 * jnp.cos(yaw), self._spawn_z])
    qpos = self._init_qpos.at[0:3].set(root).at[3:7].set(quat).at[self._qpos_idx].set(joints)
    qvel = jax.random.uniform(k_v, (self._mj_model.nv,), minval=-1.0, maxval=1.0) * cfg.noise.init_vel
    with heightfield.sphere_collider(self._collider):  # the contact arrays it collides into
      data = mjx.make_data(self._mjx_model)
    data = data.replace(qpos=qpos, qvel=qvel, ctrl=joints)
    data = self._mjx_reset_forward(self.sys, data)
    target_xy = spawn + cfg.task.target_distance_m * self._target_dir
    kin = self._kinematics(data)
    info = {
      "target_xy": target_xy,
      "joint_target": joints,
      "last_action": jnp.zeros(self.action_size),
      "potential": self._potential(kin, target_xy),
      "start_xy": kin.centre[:2],
    }
    if self._randomized:
      # A key of its own (folded, not split from `rng`): the nominal draws above stay the same.
      k_episode, info["draw_rng"], info["obs_rng"] = jax.random.split(jax.random.fold_in(rng, 1), 3)
      info["latency"], info["imu_bias"] = randomize.draw_episode(self.draws, k_episode)
      info["action_queue"] = jnp.zeros((self._config.randomize.latency_steps + 1, self.action_size))
    info.update(self._command_reset(k_episode_command(rng)))
    obs = self._observation(data, kin, info, self._projections(data, kin, info), previous=None)
    metrics = {f"reward/{name}": jnp.zeros(()) for name in self.REWARD_TERMS}
    metrics.update({"forward_speed": jnp.zeros(()), "nonfinite": jnp.zeros(()), "distance": jnp.zeros(())})
    return State(data, obs, jnp.zeros(()), jnp.zeros(()), metrics, info)

  def _potential(self, kin, target_xy):
    return rewards.potential(jnp.linalg.norm(target_xy - kin.centre[:2]), self._potential_dt)

  def _physics(self, data, target):
    data = data.replace(ctrl=target)
    return jax.lax.fori_loop(0, self._n_substeps, lambda _, d: self._mjx_step(self.sys, d), data)

  def step(self, state: State, action: jax.Array) -> State:
    cfg = self._config
    action = jnp.clip(action, -1.0, 1.0)
    info = dict(state.info)
    start = state.pipeline_state
    fresh = start.time == 0.0  # a reset state: what info carries over belongs to an older episode
    centre0 = start.site_xpos[self._axle_site]  # all the reset values below need of the start state
    potential0 = rewards.potential(jnp.linalg.norm(info["target_xy"] - centre0[:2]), self._potential_dt)
    info["potential"] = jnp.where(fresh, potential0, info["potential"])
    info["joint_target"] = jnp.where(fresh, start.ctrl, info["joint_target"])
    info["start_xy"] = jnp.where(fresh, centre0[:2], info["start_xy"])
    info = self._command_step(info, fresh)
    applied = action
    if self._randomized:
      # Latency: the servos act on the action of `latency` control periods ago.
      pending = jnp.where(fresh, 0.0, state.info["action_queue"])
      queue = jnp.concatenate([action[None], pending[:-1]])
      applied = queue[info["latency"]]
      info["action_queue"] = queue
      info["draw_rng"], k_push, info["obs_rng"] = jax.random.split(state.info["draw_rng"], 3)
      start = start.replace(qvel=start.qvel.at[0:2].add(randomize.push_velocity(self.draws, k_push)))
    prev_target = info["joint_target"]
    target = self.action_to_target(applied, prev_target)
    data = self._physics(start, target)
    finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
    # A blown-up state never leaves the env: keep the last good one and end the episode. Only
    # the fields that carry state into the next mjx.step (which recomputes all the rest), and
    # those read below, are rolled back: selecting the whole Data costs ~10% of a step.
    old = state.pipeline_state
    keep = lambda name: jnp.where(finite, getattr(data, name), getattr(old, name))
    data = data.replace(**{name: keep(name) for name in _STATE_FIELDS})
    kin = self._kinematics(data)
    info["joint_target"] = jnp.where(finite, target, prev_target)
    info["last_action"] = action
    potential_prev = info["potential"]
    info["potential"] = self._potential(kin, info["target_xy"])
    fallen = self._terminated(kin, data, info)
    proj = self._projections(data, kin, info)  # shared by the reward and the observation
    unscaled, info = self._reward_terms(
      dict(
        potential_now=info["potential"],
        potential_prev=potential_prev,
        up_proj=proj["up_proj"],
        heading_proj=proj["heading_proj"],
        action=action,
        dof_vel=data.qvel[self._qvel_idx],
        dof_pos_scaled=proj["dof_pos_scaled"],
        axle_rate_rad_s=kin.ang_vel_b[1],
        dof_vel_scale=cfg.reward.dof_vel_scale,
        joint_soft_limit=cfg.reward.joint_soft_limit,
        spin_max_rad_s=cfg.reward.spin_max_rad_s,
        progress_cap=cfg.reward.target_speed_m_s * self._dt / self._potential_dt,
        traction=self._traction_excess(data) if cfg.reward.scales.traction else 0.0,
      ),
      data,
      kin,
      info,
    )
    reward, scaled = rewards.combine(unscaled, cfg.reward.scales, fallen, cfg.reward.death_cost)
    reward = jnp.where(finite, reward, 0.0)
    done = (fallen | ~finite).astype(jnp.float32)
    # A fresh start's observation is its reset's (Brax's auto-reset puts it back), whose history
    # is that first frame alone: the stack never reaches into the episode before.
    obs = self._observation(data, kin, info, proj, previous=self.policy_obs(state.obs))
    metrics = dict(state.metrics)  # wrappers may keep their own entries here
    metrics.update({f"reward/{name}": value for name, value in scaled.items()})
    metrics["forward_speed"] = kin.lin_vel_b[0]
    metrics["nonfinite"] = (~finite).astype(jnp.float32)
    metrics["distance"] = jnp.linalg.norm(kin.centre[:2] - info["start_xy"])
    return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done, metrics=metrics, info=info)

  # ------------------------------------------------------------------ observation
  def _dof_pos_scaled(self, data):
    return obs_lib.unscale(jnp, data.qpos[self._qpos_idx], self._lower, self._upper)

  def _heading_projection(self, kin, info):
    to_target = info["target_xy"] - kin.centre[:2]
    direction = to_target / (jnp.linalg.norm(to_target) + 1e-9)
    return kin.forward[:2] @ direction

  def _projections(self, data, kin, info):
    return {
      "up_proj": self._up_projection(kin),
      "heading_proj": self._heading_projection(kin, info),
      "dof_pos_scaled": self._dof_pos_scaled(data),
    }

  def _inputs(self, data, kin, info, proj):
    to_target = info["target_xy"] - kin.centre[:2]
    return obs_lib.ObservationInputs(
      base_height=kin.centre[2],
      lin_vel=kin.lin_vel_b,
      ang_vel=kin.ang_vel_b,
      yaw=kin.yaw,
      roll=kin.roll,
      angle_to_target=jnp.arctan2(to_target[1], to_target[0]) - kin.yaw,
      up_proj=proj["up_proj"],
      heading_proj=proj["heading_proj"],
      base_pitch=kin.pitch,
      dof_pos_scaled=proj["dof_pos_scaled"],
      dof_vel=data.qvel[self._qvel_idx],
      last_action=info["last_action"],
    )

  def _observation(self, data, kin, info, proj, previous):
    """The observation after `previous` (the last one's policy part; None at reset): the policy's
    frame stacked on its history (`obs.history_steps`), and with a privileged critic its own."""
    measured, privileged = self._frames(data, kin, info, proj)
    stacked = obs_lib.stack_history(jnp, measured, previous, self._history_steps)
    return stacked if privileged is None else {"state": stacked, "privileged_state": privileged}

  def _frames(self, data, kin, info, proj):
    """(what the robot measures now [frame], the critic's privileged observation or None)."""
    inputs = self._inputs(data, kin, info, proj)
    cfg = self._config
    command = self._command_obs(info)

    def build(x):
      out = obs_lib.build_observation(jnp, x, cfg.obs.angular_velocity_scale, cfg.reward.dof_vel_scale)
      return out if command is None else jnp.concatenate([out, command])

    if not self._randomized:
      return build(inputs), None
    tilt_in_fields = cfg.randomize.imu_tilt_model == "fields"
    if not tilt_in_fields:  # what a tilted board measures: the orientation-derived inputs again
      tilted = self._kinematics(data, imu_bias=info["imu_bias"])
      inputs_measured = self._inputs(data, tilted, info, self._projections(data, tilted, info))
    else:
      inputs_measured = inputs
    noisy = randomize.noisy_inputs(
      inputs_measured, self.draws, info["imu_bias"], self._upper - self._lower, info["obs_rng"], tilt_in_fields
    )
    measured = build(noisy)
    if not cfg.randomize.privileged_critic:
      return measured, None
    privileged = randomize.privileged_values(self.sys, info["latency"], info["imu_bias"])
    return measured, jnp.concatenate([build(inputs), privileged])
