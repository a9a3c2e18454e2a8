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


class SimBackend:
  """Steps MuJoCo by one control period per `advance()`; `write()` sets the position targets."""

  def __init__(self, scene: str = "flat", initial_joints=None, terrain_amplitude_m: float = 0.01):
    self.model = robot_model.load_model(scene, terrain_amplitude_m)
    self.data = mujoco.MjData(self.model)
    m = self.model
    joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in c.ACTUATED_JOINTS]
    self._qpos = np.array([m.jnt_qposadr[j] for j in joints])
    self._qvel = np.array([m.jnt_dofadr[j] for j in joints])
    self._imu = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, c.IMU_SITE)
    self._root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, c.ROOT_BODY)
    self.axle_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, c.AXLE_SITE)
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
    return Measurement(
      t_s=float(d.time),
      joint_pos=d.qpos[self._qpos].copy(),
      joint_vel=d.qvel[self._qvel].copy(),
      imu_quat=d.xquat[self._root].copy(),
      imu_gyro=d.qvel[3:6].copy(),  # free joint: body frame
      imu_acc=rot.T @ self._acc,
    )

  def write(self, targets) -> None:
    self.data.ctrl[:] = targets

  def advance(self) -> None:
    for _ in range(c.N_SUBSTEPS):
      mujoco.mj_step(self.model, self.data)
    vel = self._imu_velocity()
    self._acc = (vel - self._last_vel) / c.CONTROL_DT_S + np.array([0.0, 0.0, c.GRAVITY_M_S2])
    self._last_vel = vel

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
