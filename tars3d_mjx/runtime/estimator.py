"""State estimation on the robot: orientation from the IMU; axle velocity from the IMU's
acceleration fused with leg odometry by a complementary filter; axle height from the kinematics.

Leg odometry assumes a foot-arc point is a rolling, non-slipping contact: the axle then moves
at omega_leg x (axle - contact), with omega_leg the angular velocity of the leg that carries
that contact, less the rate at which that leg's slide moves the foot along the leg. The contact
is the leg, among those whose lowest point lies within `contact_window_m` of the lowest of all,
whose odometry agrees best with the velocity the IMU predicts for this period: a swinging foot a
few millimetres up cannot be told from the stance foot by kinematics alone once the encoders and
the orientation are noisy (choosing the lowest then reads a walk's speed 20 % low), but it moves. The
IMU sits on L1; each hip adds its rate about the axle to the legs past it (using the IMU leg's
own rate for every contact is right only while L1 stands). The integrated acceleration is that
of the IMU's point, on the axle at L1, which moves at the centre's velocity plus omega x its
offset; it follows fast changes and the odometry removes its drift. `blend` is the weight kept
on the integrated IMU per period.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tars3d_mjx import constants as c

LEG_Y_M = np.array([sum(c.LEG_PITCH_M) / 2 - sum(c.LEG_PITCH_M[:i]) for i in range(c.NUM_LEGS)])


def quat_to_mat(q) -> np.ndarray:
  w, x, y, z = q / np.linalg.norm(q)
  return np.array(
    [
      [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
  )


def _rot_y(a):
  ca, sa = np.cos(a), np.sin(a)
  return np.array([[ca, 0.0, sa], [0.0, 1.0, 0.0], [-sa, 0.0, ca]])


def leg_rotations(imu_rot, hips) -> list[np.ndarray]:
  """World rotation of each leg: L1 is the IMU leg; each hip turns the next about the axle."""
  out = [imu_rot]
  for q in hips:
    out.append(out[-1] @ _rot_y(q))
  return out


def foot_points(legs, slides) -> np.ndarray:
  """[legs, 3]: the world vector from the axle centre to each leg's lowest foot-arc point, from
  the legs' world rotations (`leg_rotations`) and the slides' positions."""
  half = c.ARC_SPAN_RAD / 2
  out = []
  for rot, y, d in zip(legs, LEG_Y_M, slides):
    down = rot.T @ np.array([0.0, 0.0, -1.0])  # world down in the leg frame
    best = None
    for sign in (-1.0, 1.0):  # bottom arc about -z, top arc about +z
      ang = np.clip(np.arctan2(down[0], sign * down[2]), -half, half)
      p = rot @ np.array([c.ARC_RADIUS_M * np.sin(ang), y, sign * c.ARC_RADIUS_M * np.cos(ang) + d])
      if best is None or p[2] < best[2]:
        best = p
    out.append(best)
  return np.array(out)


def leg_angular_velocity(imu_rot, imu_omega_world, hip_vel, leg: int) -> np.ndarray:
  """World angular velocity of leg `leg`: L1's (the IMU's) plus the hip rates before it, all
  about the axle (leg_rotations: each hip turns the next leg about the previous leg's y)."""
  return imu_omega_world + imu_rot[:, 1] * float(np.sum(hip_vel[:leg]))


@dataclass
class Estimate:
  rot: np.ndarray  # [3, 3] IMU leg in the world
  omega: np.ndarray  # [3] world rad/s
  lin_vel: np.ndarray  # [3] world m/s, axle centre
  position: np.ndarray  # [3] world m, axle centre (dead-reckoned xy, kinematic height)


@dataclass
class ComplementaryEstimator:
  dt_s: float = c.CONTROL_DT_S
  blend: float = 0.9
  start_xy: tuple = (0.0, 0.0)
  contact_window_m: float = 0.005  # 0: always the lowest foot
  _vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
  _xy: np.ndarray = None

  def update(self, meas) -> Estimate:
    rot = quat_to_mat(np.asarray(meas.imu_quat, float))
    omega = rot @ np.asarray(meas.imu_gyro, float)
    joint_pos, joint_vel = np.asarray(meas.joint_pos, float), np.asarray(meas.joint_vel, float)
    n_hips = len(c.HIP_JOINTS)
    legs = leg_rotations(rot, joint_pos[:n_hips])
    points = foot_points(legs, joint_pos[n_hips:])
    lowest = int(np.argmin(points[:, 2]))
    hip_vel, slide_vel = joint_vel[:n_hips], joint_vel[n_hips:]
    acc_world = rot @ np.asarray(meas.imu_acc, float) - np.array([0.0, 0.0, c.GRAVITY_M_S2])
    # The IMU sits on the axle at L1, off its centre: the accelerometer integrates to the velocity
    # of that point, which differs from the centre's by omega x (IMU - centre). The filter keeps
    # the IMU point's velocity and reports the centre's.
    lever = np.cross(omega, rot @ np.array([0.0, LEG_Y_M[0], 0.0]))
    predicted = self._vel + acc_world * self.dt_s - lever  # the centre's, from the IMU alone
    best = None
    for leg in range(len(points)):
      if points[leg, 2] - points[lowest, 2] > self.contact_window_m:  # (the lowest always qualifies)
        continue
      v = np.cross(leg_angular_velocity(rot, omega, hip_vel, leg), -points[leg])
      # The contact foot's slide moves the foot along its leg's z: the axle moves the other way.
      v = v - legs[leg][:, 2] * slide_vel[leg]
      miss = float(np.linalg.norm(v - predicted))
      if best is None or miss < best[0]:
        best = (miss, v)
    v_odom = best[1]
    self._vel = self.blend * (self._vel + acc_world * self.dt_s) + (1 - self.blend) * (v_odom + lever)
    vel = self._vel - lever
    if self._xy is None:
      self._xy = np.array(self.start_xy, float)
    self._xy = self._xy + vel[:2] * self.dt_s
    return Estimate(rot, omega, vel, np.array([*self._xy, -points[lowest, 2]]))
