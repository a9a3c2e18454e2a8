"""The `sim` backend: plain MuJoCo (C, CPU) on the same MJCF, read and written like the robot.

It reports what the robot's sensors report: joint positions and velocities (servo encoders),
and an IMU on L1 (orientation quaternion, body-frame gyro, body-frame specific force, the last
by differencing the IMU's velocity over a control period as an accelerometer would see it).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from tars3d_mjx import constants as c
from tars3d_mjx import model as robot_model


@dataclass
class Measurement:
  t_s: float
  joint_pos: np.ndarray  # [7] rad / m, actuator order
  joint_vel: np.ndarray  # [7]
  imu_quat: np.ndarray  # [4] w x y z, L1 in the world
  imu_gyro: np.ndarray  # [3] rad/s, L1 body frame
  imu_acc: np.ndarray  # [3] m/s^2 specific force, L1 body frame
  imu_stamp_s: float | None = None  # when the IMU sample was taken (None: with t_s)
  ok: bool = True  # False: the backend could not read the bus this period
  fault: str = ""


@dataclass
class Mismatch:
  """How the simulated robot differs from the nominal model, as in a robustness case: physics
  factors (`randomize.Factors`, applied to the model), command latency in control periods,
  sensor noise half-widths (gyro rad/s, orientation rad, hip position rad, slide position m, joint
  velocity), an IMU
  bias (gyro [3] rad/s, tilt [2] rad) and velocity pushes (largest kick m/s, chance per period)."""

  factors: object = None
  latency_steps: int = 0
  noise_gyro_rad_s: float = 0.0
  noise_orientation_rad: float = 0.0
  noise_joint_pos: float = 0.0  # hips (rad)
  noise_slide_pos_m: float = 0.0
  noise_joint_vel: float = 0.0
  imu_bias: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
  push_m_s: float = 0.0
  push_probability: float = 0.0


def _rotate_small(quat: np.ndarray, angles: np.ndarray) -> np.ndarray:
  """The orientation `quat` (w x y z) turned by the small body-frame rotation vector `angles`."""
  delta = np.zeros(4)
  mujoco.mju_axisAngle2Quat(delta, angles / (np.linalg.norm(angles) + 1e-12), float(np.linalg.norm(angles)))
  out = np.zeros(4)
  mujoco.mju_mulQuat(out, quat, delta)
  return out


class SimBackend:
  """Steps MuJoCo by one control period per `advance()`; `write()` sets the position targets.

  `physics`: the MJX env's `physics` settings ({"integrator", "solver_iterations",
  "max_contact_points"}, and on the heightfield "terrain_feet" and "terrain_foot_spheres" where
  given), so that the runtime steps the physics a policy trained with; None keeps
  the MJCF's (implicitfast, MuJoCo's default iterations). `mismatch`: a `Mismatch` (robustness
  cases); `seed` draws its noise and pushes."""

  def __init__(
    self,
    scene: str = "flat",
    initial_joints=None,
    terrain_amplitude_m: float = 0.01,
    physics: dict | None = None,
    mismatch: Mismatch | None = None,
    seed: int = 0,
  ):
    feet = {k: physics[k] for k in ("terrain_feet", "terrain_foot_spheres") if physics and k in physics}
    self.model = robot_model.load_model(scene, terrain_amplitude_m, **feet)
    if physics is not None:
      from tars3d_mjx.envs.base import INTEGRATORS

      robot_model.check_choice("physics.integrator", physics["integrator"], tuple(INTEGRATORS))
      self.model.opt.integrator = INTEGRATORS[physics["integrator"]]
      robot_model.set_solver(self.model, physics["solver_iterations"], physics["max_contact_points"])
    self.mismatch = mismatch or Mismatch()
    n_hips = len(c.HIP_JOINTS)
    self._pos_half = np.array(
      [self.mismatch.noise_joint_pos] * n_hips + [self.mismatch.noise_slide_pos_m] * (len(c.ACTUATED_JOINTS) - n_hips)
    )
    if self.mismatch.factors is not None:
      from tars3d_mjx import randomize

      randomize.apply_to_mj_model(self.model, self.mismatch.factors)
    self._rng = np.random.default_rng(seed)
    self._queue: list[np.ndarray] = []
    # After each advance(): (axle centre [3], axle direction [3], legs' long axes [4, 3],
    # mechanical power W), for falls and cost of transport (robustness cases); off by default.
    self.history: list | None = None
    self.data = mujoco.MjData(self.model)
    m = self.model
    joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in c.ACTUATED_JOINTS]
    self._qpos = np.array([m.jnt_qposadr[j] for j in joints])
    self._qvel = np.array([m.jnt_dofadr[j] for j in joints])
    self._imu = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, c.IMU_SITE)
    self._root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, c.ROOT_BODY)
    self.axle_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, c.AXLE_SITE)
    self._legs = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in c.LEG_BODIES])
    if initial_joints is not None:
      self.data.qpos[self._qpos] = initial_joints
      self.data.ctrl[:] = initial_joints
    mujoco.mj_forward(m, self.data)
    self._last_vel = self._imu_velocity()
    self._acc = np.array([0.0, 0.0, c.GRAVITY_M_S2])

  def _imu_velocity(self) -> np.ndarray:
    v = np.zeros(6)
    mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._imu, v, 0)
    return v[3:]

  def read(self) -> Measurement:
    d = self.data
    rot = d.xmat[self._root].reshape(3, 3)
    mm = self.mismatch
    n = len(self._qpos)
    u = lambda half, size: half * self._rng.uniform(-1.0, 1.0, size)
    bias = np.asarray(mm.imu_bias, float)
    # A mounting tilt and filter noise about the board's x and z axes (y is the axle).
    tilt = np.array([bias[3], 0.0, bias[4]]) + u(mm.noise_orientation_rad, 3)
    quat = d.xquat[self._root].copy()
    return Measurement(
      t_s=float(d.time),
      joint_pos=d.qpos[self._qpos] + self._pos_half * u(1.0, n),
      joint_vel=d.qvel[self._qvel] + u(mm.noise_joint_vel, n),
      imu_quat=_rotate_small(quat, tilt) if np.any(tilt) else quat,
      imu_gyro=d.qvel[3:6] + bias[:3] + u(mm.noise_gyro_rad_s, 3),  # free joint: body frame
      imu_acc=rot.T @ self._acc,
    )

  def write(self, targets) -> None:
    """Command position targets; with latency they reach the servos `latency_steps` periods later."""
    self._queue.append(np.array(targets, float))
    delay = self.mismatch.latency_steps
    self.data.ctrl[:] = self._queue[max(len(self._queue) - 1 - delay, 0)]
    del self._queue[: max(len(self._queue) - 1 - delay, 0)]

  def advance(self) -> None:
    mm = self.mismatch
    if mm.push_m_s > 0 and self._rng.uniform() < mm.push_probability:
      angle = self._rng.uniform(-np.pi, np.pi)
      self.data.qvel[0:2] += mm.push_m_s * self._rng.uniform() * np.array([np.cos(angle), np.sin(angle)])
    for _ in range(c.N_SUBSTEPS):
      mujoco.mj_step(self.model, self.data)
    vel = self._imu_velocity()
    self._acc = (vel - self._last_vel) / c.CONTROL_DT_S + np.array([0.0, 0.0, c.GRAVITY_M_S2])
    self._last_vel = vel
    if self.history is not None:
      d, n = self.data, len(self._qvel)
      rot = d.xmat[self._root].reshape(3, 3)
      legs = d.xmat[self._legs].reshape(-1, 3, 3)[:, :, 2]
      power = float(np.abs(d.actuator_force[:n] * d.qvel[self._qvel]).sum())
      self.history.append((d.site_xpos[self.axle_site].copy(), rot[:, 1].copy(), legs.copy(), power))

  def ground_truth(self) -> dict:
    """Axle centre position [3] and velocity [3], world frame (for tests and logs)."""
    v = np.zeros(6)
    mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self.axle_site, v, 0)
    return {"centre": self.data.site_xpos[self.axle_site].copy(), "lin_vel": v[3:].copy()}

  def torque_off(self, joints=None) -> None:
    """Servos limp: zero position gains, so the actuators produce no force (`joints`: the
    actuator indices to disable; all by default)."""
    index = slice(None) if joints is None else np.asarray(joints, int)
    self.model.actuator_gainprm[index, 0] = 0.0
    self.model.actuator_biasprm[index, :3] = 0.0

  def close(self) -> None:
    pass
