"""Domain randomization: what the real robot may differ in, drawn per env in training.

Two parts, both configured under the env config's `randomize.*` keys:

- `model_fn(config, env)`: the physics draws. A pure function from (MJX model, rng keys) to a
  model with per-env fields and the vmap axes of those fields: Brax's `ppo.train` takes it as
  `randomization_fn` and its `DomainRandomizationVmapWrapper` vmaps the env over the drawn
  models (training and evaluation envs alike).
- The env's own draws (`Tars3dEnv` reads the same keys): action latency per episode,
  observation noise per field, an IMU bias per episode and velocity pushes at random times.

Every range is a spread about the nominal value (a factor 1 +- spread, an offset +- spread, or a
sag 1 - [0, sag]); with every range at 0 the randomized env computes what the nominal env
computes. `enabled=False` (the default of the env config) is the nominal env itself.
"""

from __future__ import annotations

import types
from typing import NamedTuple

import jax
import jax.numpy as jnp
import ml_collections
import mujoco
import numpy as np

from tars3d_mjx import constants as c

# The `robust` profile: the ranges the full (GPU) config trains with, each with its physical reason.
RANGES = {
  # ---------------------------------------------------------------- physics (model_fn)
  # Floor and pad friction x (1 +- spread): tiles to carpet, worn or dusty PLA pads.
  "friction": 0.5,
  # The friction draws lean toward the slippery edge, where a gait must change (a grippy floor
  # only helps): factor = 1 - spread + 2 spread u^power, u uniform on [0, 1]. 1: uniform; 2: a
  # third of the envs below x0.6 (at spread 0.5) against a tenth, the median x0.75.
  "friction_power": 2.0,
  # Leg shell and foot-frame masses x (1 +- spread): wiring, screws and print infill vary.
  "mass": 0.1,
  # Each leg's centre of mass shifted by +- this (m) on each axis: battery and board placement.
  "com_offset_m": 0.003,
  # Hip servo position gain x (1 +- spread): unit-to-unit spread of the Dynamixel's P gain loop.
  "hip_kp": 0.2,
  # Hip servo torque limit x (1 - [0, sag]): battery sag from 12 V under load.
  "hip_torque_sag": 0.2,
  # Shank slide gain x (1 +- spread): the rack-and-pinion's backlash and belt stretch.
  "slide_kp": 0.2,
  # Shank slide force limit x (1 - [0, sag]): the same battery sag on the shank servos.
  "slide_force_sag": 0.2,
  # Joint armature x (1 +- spread): the servo's reflected rotor inertia is known only roughly.
  "armature": 0.3,
  # Joint damping x (1 +- spread): gearbox viscous losses and stiction vary with temperature.
  # (Friction loss itself is not drawn: MJX builds its constraint rows only for joints whose
  # nominal friction loss is > 0, and the nominal model has none.)
  "damping": 0.5,
  # ---------------------------------------------------------------- the env's draws
  # Command latency: latency_min_steps..latency_steps control periods, drawn per episode (bus
  # round trip and the servo's own update); latency_steps also sizes the env's action queue.
  "latency_min_steps": 0,
  "latency_steps": 2,
  # Observation noise (uniform +-, per step), per field, in the field's own units before scaling:
  "noise_gyro_rad_s": 0.1,  # the IMU gyro's noise density at 100 Hz
  "noise_orientation_rad": 0.02,  # the IMU's orientation filter (yaw, roll, pitch)
  "noise_joint_pos": 0.005,  # hips: encoder quantisation (0.088 deg) and gear backlash (rad, 0.29 deg)
  # Shank slides (m): the same encoder turns a ~13 mm pinion (78 mm/s at the servo's ~6 rad/s),
  # so a count is 0.02 mm; the rack's backlash dominates.
  "noise_slide_pos_m": 0.001,
  "noise_joint_vel": 0.1,  # the servos' velocity estimate is a finite difference
  "noise_lin_vel_m_s": 0.05,  # the estimator's base velocity, from legs and IMU
  "noise_height_m": 0.005,  # the estimator's axle height
  # IMU bias per episode (uniform +-): gyro offset and a mounting tilt of the board.
  "imu_gyro_bias_rad_s": 0.03,
  "imu_tilt_bias_rad": 0.02,
  # Pushes: a horizontal velocity kick of up to this (m/s) at random times, on average every
  # `push_interval_s`; a nudge by hand or a bump into something.
  "push_m_s": 0.3,
  "push_interval_s": 3.0,
}

# The ranges that scale a nominal value by 1 +- spread or 1 - sag: each must stay below 1.
FACTOR_KEYS = ("friction", "mass", "hip_kp", "slide_kp", "armature", "damping", "hip_torque_sag", "slide_force_sag")


# How the IMU's bias reaches the policy: "rotation" turns the measured orientation by the mounting
# tilt (about the board's x and z; y is the axle) before every quantity derived from it (heading,
# angles, up and heading projections, the body rates' frame) and offsets the gyro in the board's
# frame, as the runtime's `sim` backend and a real board do; "fields" adds the tilt to the roll
# and pitch observations and the gyro offset to the heading-frame rates.
IMU_TILT_MODELS = ("rotation", "fields")


def default_config(enabled: bool = False) -> ml_collections.ConfigDict:
  """The `randomize` group of an env config: the robust profile's ranges, on or off."""
  return ml_collections.ConfigDict(
    {"enabled": enabled, "privileged_critic": True, "imu_tilt_model": "rotation", **RANGES}
  )


def tilt_rotation(xp, tilt):
  """[3, 3]: the body-frame rotation of a mounting tilt [2] (rad about the board's x, then z axis
  values of one rotation vector (x, 0, z)); exactly the identity for a zero tilt."""
  v = xp.stack([tilt[0], xp.zeros_like(tilt[0]), tilt[1]])
  angle = xp.sqrt(v @ v + 1e-30)
  k = v / angle
  zero = xp.zeros_like(k[0])
  skew = xp.array([[zero, -k[2], k[1]], [k[2], zero, -k[0]], [-k[1], k[0], zero]])
  return xp.eye(3) + xp.sin(angle) * skew + (1 - xp.cos(angle)) * (skew @ skew)


def zero_ranges() -> dict:
  """Overrides that set every range to 0 (randomize.* keys): the nominal env, randomized."""
  out = {}
  for key, value in RANGES.items():
    if key in ("push_interval_s", "latency_min_steps", "friction_power"):
      continue
    out[f"randomize.{key}"] = 0 if isinstance(value, int) else 0.0
  return out


def check_config(cfg) -> None:
  """Raise ValueError naming a range that is negative or out of its physical bounds."""
  for key in RANGES:
    value = cfg[key]
    if value < 0:
      raise ValueError(f"randomize.{key} = {value} must be >= 0 (a spread about the nominal value)")
  if cfg.friction_power <= 0:
    raise ValueError(f"randomize.friction_power = {cfg.friction_power} must be > 0 (1: uniform draws)")
  for key in FACTOR_KEYS:
    if cfg[key] >= 1.0:
      raise ValueError(f"randomize.{key} = {cfg[key]} must be below 1 (a factor 1 - {cfg[key]} would be <= 0)")
  if cfg.imu_tilt_model not in IMU_TILT_MODELS:
    raise ValueError(f"randomize.imu_tilt_model = {cfg.imu_tilt_model!r}; valid: {', '.join(IMU_TILT_MODELS)}")
  if cfg.push_interval_s <= 0:
    raise ValueError(f"randomize.push_interval_s = {cfg.push_interval_s} must be > 0 (mean seconds between pushes)")
  for key in ("latency_min_steps", "latency_steps"):
    if not isinstance(cfg[key], int):
      raise ValueError(f"randomize.{key} = {cfg[key]!r} must be an integer number of control periods")
  if cfg.latency_min_steps > cfg.latency_steps:
    raise ValueError(
      f"randomize.latency_min_steps = {cfg.latency_min_steps} exceeds randomize.latency_steps = {cfg.latency_steps}"
    )


class Indices:
  """Masks of the model entries the draws touch (numpy, static): bodies, actuators, dofs."""

  def __init__(self, mj_model: mujoco.MjModel):
    m = mj_model
    body = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
    self.legs = np.array([body(b) for b in c.LEG_BODIES])
    self.robot_bodies = np.array([body(b) for b in c.LEG_BODIES + c.FOOT_BODIES])
    act = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
    self.actuators = np.array([act(j) for j in c.ACTUATED_JOINTS])
    joint = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
    self.dofs = np.array([m.jnt_dofadr[joint(j)] for j in c.ACTUATED_JOINTS])
    self.nbody, self.nu, self.nv = m.nbody, m.nu, m.nv


class Factors(NamedTuple):
  """One env's physics draw, relative to nominal (a pytree: batched under vmap)."""

  friction: object  # [] factor on every geom's sliding friction
  mass: object  # [8] factors on L1..L4 and foot 1..4 (mass and inertia)
  com_offset: object  # [4, 3] m, added to each leg's centre of mass (body frame)
  kp: object  # [7] factors on each actuator's position gain (hips, then slides)
  force: object  # [7] factors on each actuator's force limit
  armature: object  # [7] factors on the actuated joints' armature
  damping: object  # [7] factors on their damping


def nominal_factors(xp=np) -> Factors:
  n = len(c.ACTUATED_JOINTS)
  return Factors(
    friction=xp.ones(()),
    mass=xp.ones(len(c.LEG_BODIES) * 2),
    com_offset=xp.zeros((len(c.LEG_BODIES), 3)),
    kp=xp.ones(n),
    force=xp.ones(n),
    armature=xp.ones(n),
    damping=xp.ones(n),
  )


def draw_factors(cfg, rng) -> Factors:
  """One env's factors, uniform over the `randomize` group's ranges, from key `rng`."""
  keys = iter(jax.random.split(rng, 12))
  n_hips, n_slides = len(c.HIP_JOINTS), len(c.SLIDE_JOINTS)

  def spread(shape, amount):
    return 1.0 + jax.random.uniform(next(keys), shape, minval=-amount, maxval=amount)

  def per_kind(hips, slides, draw):
    return jnp.concatenate([draw((n_hips,), hips), draw((n_slides,), slides)])

  sag = lambda shape, amount: 1.0 - jax.random.uniform(next(keys), shape, minval=0.0, maxval=amount)
  n = n_hips + n_slides
  lean = jax.random.uniform(next(keys), ()) ** cfg.friction_power
  return Factors(
    friction=1.0 - cfg.friction + 2.0 * cfg.friction * lean,
    mass=spread((len(c.LEG_BODIES) * 2,), cfg.mass),
    com_offset=jax.random.uniform(
      next(keys), (len(c.LEG_BODIES), 3), minval=-cfg.com_offset_m, maxval=cfg.com_offset_m
    ),
    kp=per_kind(cfg.hip_kp, cfg.slide_kp, spread),
    force=per_kind(cfg.hip_torque_sag, cfg.slide_force_sag, sag),
    armature=spread((n,), cfg.armature),
    damping=spread((n,), cfg.damping),
  )


def _scatter(xp, size, index, values, fill):
  """A [size, ...] array of `fill` with `values` at `index` (numpy or jax, no in-place writes)."""
  values = xp.asarray(values)
  out = xp.full((size,) + values.shape[1:], fill, dtype=values.dtype)
  if xp is np:
    out[index] = values
    return out
  return out.at[index].set(values)


# The model fields `apply_factors` reads and replaces.
FIELDS = (
  "geom_friction",
  "body_mass",
  "body_inertia",
  "body_ipos",
  "actuator_gainprm",
  "actuator_biasprm",
  "actuator_forcerange",
  "dof_armature",
  "dof_damping",
)


def apply_factors(xp, model, idx: Indices, f: Factors) -> dict:
  """The model fields under factors `f`: {field name: new array}. `model` is an `mjx.Model`
  (xp = jax.numpy) or a `mujoco.MjModel` (xp = numpy); the same arithmetic for both."""
  kp = _scatter(xp, idx.nu, idx.actuators, f.kp, 1.0)
  force = _scatter(xp, idx.nu, idx.actuators, f.force, 1.0)
  mass = _scatter(xp, idx.nbody, idx.robot_bodies, f.mass, 1.0)
  offset = _scatter(xp, idx.nbody, idx.legs, f.com_offset, 0.0)
  col = lambda values, k: xp.stack([values if i == k else xp.ones_like(values) for i in range(10)], axis=-1)
  return {
    "geom_friction": model.geom_friction * xp.stack([f.friction, xp.ones(()), xp.ones(())]),
    "body_mass": model.body_mass * mass,
    "body_inertia": model.body_inertia * mass[:, None],
    "body_ipos": model.body_ipos + offset,
    # A position actuator is gain kp on the target and bias -kp on the position: both scale.
    "actuator_gainprm": model.actuator_gainprm * col(kp, 0),
    "actuator_biasprm": model.actuator_biasprm * col(kp, 1),
    "actuator_forcerange": model.actuator_forcerange * force[:, None],
    "dof_armature": model.dof_armature * _scatter(xp, idx.nv, idx.dofs, f.armature, 1.0),
    "dof_damping": model.dof_damping * _scatter(xp, idx.nv, idx.dofs, f.damping, 1.0),
  }


def apply_to_mj_model(mj_model: mujoco.MjModel, f: Factors) -> None:
  """Change a C MuJoCo model in place to factors `f` (the runtime `sim` backend's mismatch)."""
  fields = apply_factors(np, mj_model, Indices(mj_model), f)
  # The compiler marks a body whose inertial frame is its own frame (`body_sameframe`), and C
  # MuJoCo's kinematics then place its centre of mass at the body origin without reading
  # body_ipos; MJX always reads body_ipos. A body whose centre of mass moves loses the mark.
  moved = np.any(fields["body_ipos"] != mj_model.body_ipos, axis=1)
  mj_model.body_sameframe[moved] = 0
  for name, value in fields.items():
    getattr(mj_model, name)[...] = value


def model_fn(cfg, mj_model: mujoco.MjModel):
  """Brax's `randomization_fn` for env config group `cfg` (the `randomize` ConfigDict):
  (model, rng [num_envs, 2]) -> (model with per-env fields, its vmap in_axes)."""
  check_config(cfg)
  idx = Indices(mj_model)

  # One program for every env's draws and fields: Brax calls this eagerly, where op by op under
  # vmap it was about a hundred small programs, each compiled on its own (a few seconds of start-up).
  @jax.jit
  def draw_fields(arrays, rng):
    model = types.SimpleNamespace(**arrays)
    return jax.vmap(lambda key: apply_factors(jnp, model, idx, draw_factors(cfg, key)))(rng)

  def randomize(model, rng):
    fields = draw_fields({name: getattr(model, name) for name in FIELDS}, rng)
    batched = model.tree_replace(fields)
    in_axes = jax.tree_util.tree_map(lambda _: None, model)
    in_axes = in_axes.tree_replace({name: 0 for name in fields})
    return batched, in_axes

  return randomize


def privileged_values(model, latency, imu_bias) -> jax.Array:
  """What the critic may see beyond the clean observation, from one env's model and draws: floor
  friction, the robot's total mass, each actuator's gain and force limit, the latency (control
  periods) and the IMU bias [5]. Unscaled: the observation normaliser scales them."""
  return jnp.concatenate(
    [
      model.geom_friction[:1, 0],
      model.body_mass.sum()[None],
      model.actuator_gainprm[:, 0],
      model.actuator_forcerange[:, 1],
      jnp.asarray(latency, jnp.float32)[None],
      imu_bias,
    ]
  )


PRIVILEGED_SIZE = 1 + 1 + 2 * len(c.ACTUATED_JOINTS) + 1 + 5


class EnvDraws(NamedTuple):
  """The env's own draw ranges as arrays: the env reads them when it is traced, so a robustness
  case can swap them without compiling again (`Tars3dEnv.draws`)."""

  latency_min: object  # [] int control periods
  latency_max: object  # [] int
  noise: object  # [9] half-widths: height, lin_vel, gyro, yaw, roll, pitch, hip pos, joint vel, slide pos
  gyro_bias: object  # [] rad/s, per episode
  tilt_bias: object  # [] rad, per episode (roll and pitch)
  push_m_s: object  # [] largest kick
  push_probability: object  # [] per control step


def env_draws(cfg, control_dt_s: float) -> EnvDraws:
  """The `randomize` group's env-side ranges as an `EnvDraws` of jax arrays."""
  f = lambda v: jnp.asarray(v, jnp.float32)
  return EnvDraws(
    latency_min=jnp.asarray(cfg.latency_min_steps, jnp.int32),
    latency_max=jnp.asarray(cfg.latency_steps, jnp.int32),
    noise=f(
      [
        cfg.noise_height_m,
        cfg.noise_lin_vel_m_s,
        cfg.noise_gyro_rad_s,
        cfg.noise_orientation_rad,
        cfg.noise_orientation_rad,
        cfg.noise_orientation_rad,
        cfg.noise_joint_pos,
        cfg.noise_joint_vel,
        cfg.noise_slide_pos_m,
      ]
    ),
    gyro_bias=f(cfg.imu_gyro_bias_rad_s),
    tilt_bias=f(cfg.imu_tilt_bias_rad),
    push_m_s=f(cfg.push_m_s),
    push_probability=f(min(control_dt_s / cfg.push_interval_s, 1.0)),
  )


def noisy_inputs(inputs, draws: EnvDraws, imu_bias, dof_range, rng, tilt_in_fields: bool = True):
  """Observation inputs as the robot measures them: each field with uniform noise of its
  half-width and the episode's IMU bias [5] (gyro [3], then the board's tilt [2]; with
  `tilt_in_fields` the gyro offset is added to the body rates and the tilt to roll and pitch,
  otherwise the inputs were derived from the biased IMU already). Projections derived from the
  orientation (up, heading, bearing) get the orientation noise added directly.
  `dof_range`: [7] joint range widths (the scaled joint positions span 2 over each)."""
  keys = iter(jax.random.split(rng, 11))
  h_height, h_vel, h_gyro, h_yaw, h_roll, h_pitch, h_pos, h_dvel, h_slide = draws.noise
  u = lambda shape, half: half * jax.random.uniform(next(keys), shape, minval=-1.0, maxval=1.0)
  yaw_noise = u((), h_yaw)
  n = inputs.dof_vel.shape[-1]
  n_hips = len(c.HIP_JOINTS)
  pos_half = jnp.concatenate([jnp.full((n_hips,), h_pos), jnp.full((n - n_hips,), h_slide)])
  return type(inputs)(
    base_height=inputs.base_height + u((), h_height),
    lin_vel=inputs.lin_vel + u((3,), h_vel),
    ang_vel=inputs.ang_vel + u((3,), h_gyro) + (imu_bias[:3] if tilt_in_fields else 0.0),
    yaw=inputs.yaw + yaw_noise,
    roll=inputs.roll + u((), h_roll) + (imu_bias[3] if tilt_in_fields else 0.0),
    angle_to_target=inputs.angle_to_target - yaw_noise,
    up_proj=inputs.up_proj + u((), h_roll),
    heading_proj=inputs.heading_proj + u((), h_yaw),
    base_pitch=inputs.base_pitch + u((), h_pitch) + (imu_bias[4] if tilt_in_fields else 0.0),
    dof_pos_scaled=inputs.dof_pos_scaled + u((n,), 1.0) * pos_half * 2.0 / dof_range,
    dof_vel=inputs.dof_vel + u((n,), h_dvel),
    last_action=inputs.last_action,
  )


def draw_episode(draws: EnvDraws, rng):
  """(latency in control periods, IMU bias [5]) of one episode."""
  k_lat, k_gyro, k_tilt = jax.random.split(rng, 3)
  latency = jax.random.randint(k_lat, (), draws.latency_min, draws.latency_max + 1)
  gyro = draws.gyro_bias * jax.random.uniform(k_gyro, (3,), minval=-1.0, maxval=1.0)
  tilt = draws.tilt_bias * jax.random.uniform(k_tilt, (2,), minval=-1.0, maxval=1.0)
  return latency, jnp.concatenate([gyro, tilt])


def push_velocity(draws: EnvDraws, rng):
  """A horizontal velocity kick [2] (m/s), zero unless a push happens this step."""
  k_when, k_dir, k_size = jax.random.split(rng, 3)
  happens = jax.random.uniform(k_when) < draws.push_probability
  angle = jax.random.uniform(k_dir, (), minval=-jnp.pi, maxval=jnp.pi)
  size = draws.push_m_s * jax.random.uniform(k_size)
  return jnp.where(happens, size, 0.0) * jnp.array([jnp.cos(angle), jnp.sin(angle)])
