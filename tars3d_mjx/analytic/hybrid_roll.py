"""The double rimless wheel as a hybrid system: two 8-spoke wheels on one axle, the inner hip
between them, contacts alternating left / right (the paper's eight-step rolling cycle).

Reduced planar model. The hub is a point mass m at the axle; each wheel is a rigid star of
massless spokes of length l with inertia I_w about the axle (its leg pair's). The stance wheel
pivots on its contact spoke at angle theta from the vertical (+: hub ahead of the contact); the
airborne wheel sits at phi relative to it (its spokes at theta + phi + 2 alpha k). The hip servo
applies tau to the airborne wheel and -tau to the stance one, so (from the Lagrangian)
    (m l^2 + I_w) theta'' = m g l sin(theta) - tau,        I_w (theta'' + phi'') = tau.
Hip law: phi* = c theta, tau = clip(kp (c theta - phi) - kd (phi' - c theta'), +-tau_max).
Why this law: the airborne spoke nearest the stance one (theta + phi) stays off the ground only
while |theta + phi| > |theta|, i.e. phi has theta's sign (c > 0); so phi must pass 0 with theta.
Its leading spoke (theta + phi - 2 alpha) meets the ground at -theta when 2 theta + c theta =
2 alpha: the contacts alternate, at delta = 4 alpha / (2 + c) between the spokes, and after the
swap phi = -c theta_c = c (-theta_c) holds the law again. Impact (inelastic, no slip, the hip
passes no impulse): the angular momentum of the whole about the new contact and that of the
lifting wheel about the axle are kept,
    theta'+ = (m l^2 cos(delta) theta'- + I_w omega_new-) / (m l^2 + I_w),
the paper's theta'+ = theta'- cos(2 alpha) when I_w -> 0 and delta -> 2 alpha (c -> 0). The stance
leg's extension just before touchdown adds J / (m l^2) to theta'- (the paper's reading).

Each wheel turns delta in its stance and delta + 2 c theta_c in the air: (2 + c) delta = 4 alpha =
one quadrant per two contacts, so eight contacts make one body roll, and the inner hip swings only
between -+c theta_c, far inside +-150 deg. `step_map` is the Poincare map on the post-impact state
(theta, theta', phi, phi'); `fixed_point` gives the limit cycle and its Floquet multipliers,
`cycle` the eight contacts.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np

from tars3d_mjx import constants as c
from tars3d_mjx.analytic.rolling import G


@dataclass(frozen=True)
class HybridParams:
  mass_kg: float = c.TOTAL_MASS_KG  # paper
  length_m: float = c.PAPER_LEG_LENGTH_M  # paper: spoke = foot-arc radius
  spokes: int = 8  # paper: 2 alpha = 45 deg
  wheel_inertia: float = 0.0037  # model: one leg pair about the axle (2 x 0.00186 kg m^2, MJCF)
  lead_gain: float = 0.5  # c in phi* = c theta (the airborne wheel's lead per stance angle)
  hip_kp: float = c.HIP_KP  # N m/rad
  hip_kd: float = 0.5  # N m s/rad, about critical for I_w and kp
  hip_torque_max: float = c.SERVO_STALL_TORQUE_NM  # N m
  impulse: float = 0.0  # J per contact (N m s), the stance leg's extension
  dt: float = 1e-4  # RK4 step (s); the stance lasts ~0.25 s

  @property
  def alpha(self) -> float:
    return math.pi / self.spokes

  def check(self) -> "HybridParams":
    for name in ("mass_kg", "length_m", "wheel_inertia", "hip_torque_max", "dt"):
      if not getattr(self, name) > 0:
        raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
    if not self.lead_gain > 0:
      raise ValueError(f"lead_gain must be > 0 (the airborne spoke would touch the ground), got {self.lead_gain}")
    return self


def _deriv(y, p: HybridParams):
  theta, phi, w, v = y
  gain = p.lead_gain
  tau = np.clip(p.hip_kp * (gain * theta - phi) - p.hip_kd * (v - gain * w), -p.hip_torque_max, p.hip_torque_max)
  ml2 = p.mass_kg * p.length_m**2
  acc = (p.mass_kg * G * p.length_m * math.sin(theta) - tau) / (ml2 + p.wheel_inertia)
  return np.array([w, v, acc, tau / p.wheel_inertia - acc]), tau


def stance(state, p: HybridParams, t_max: float = 5.0):
  """Integrate one stance from the post-impact state (theta, phi, theta', phi') until a spoke
  lands. Returns (pre-impact state, which wheel lands: "other" | "same", stance time, hip work J,
  lowest height of the airborne wheel's nearest spoke tip in m: < 0 means it scuffed the ground)
  or None if the wheel falls back."""
  y, t, work = np.asarray(state, float), 0.0, 0.0
  clearance = math.inf
  h = p.dt

  def gaps(y):  # each > 0 until that spoke lands: the other wheel's leading one, our own next one
    return 2 * p.alpha - 2 * y[0] - y[1], p.alpha - y[0]

  def gap(y):
    return min(gaps(y))

  while t < t_max:
    k1, tau = _deriv(y, p)
    k2, _ = _deriv(y + h / 2 * k1, p)
    k3, _ = _deriv(y + h / 2 * k2, p)
    k4, _ = _deriv(y + h * k3, p)
    y_new = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    work += tau * y[3] * h
    clearance = min(clearance, p.length_m * (math.cos(y_new[0]) - math.cos(y_new[0] + y_new[1])))
    if y_new[2] <= 0 and y_new[0] < 0:
      return None  # rolled back before the top
    if gap(y_new) <= 0:
      f = gap(y) / (gap(y) - gap(y_new))  # linear interpolation to the event (error ~ h^2)
      y_hit = y + f * (y_new - y)
      g_other, g_same = gaps(y_new)
      lands = "other" if g_other <= g_same else "same"
      return y_hit, lands, t + f * h, work, clearance
    y, t = y_new, t + h
  return None


def impact(pre, lands: str, p: HybridParams):
  """Post-impact state of the new stance, and the angle delta between the spokes."""
  theta, phi, w, v = pre
  ml2 = p.mass_kg * p.length_m**2
  w = w + p.impulse / ml2  # the extension impulse just before touchdown
  if lands == "same":  # the stance wheel's own next spoke: the point-foot rimless wheel
    delta = 2 * p.alpha
    w_post = (ml2 * math.cos(delta) * w + p.wheel_inertia * w) / (ml2 + p.wheel_inertia)
    # The airborne wheel keeps its rate; relative to the new stance it moves by the change.
    return np.array([-theta, phi, w_post, v + w - w_post]), delta
  delta = 2 * theta
  omega_new = w + v  # the landing wheel's rate
  w_post = (ml2 * math.cos(delta) * w + p.wheel_inertia * omega_new) / (ml2 + p.wheel_inertia)
  # Roles swap: the lifting wheel (rate w) sits at -phi relative to the new stance spoke set.
  return np.array([-theta, -phi, w_post, w - w_post]), delta


def step_map(x, p: HybridParams):
  """Poincare map on the post-impact state (theta, theta', phi, phi') -> the next one, plus the
  step's record; None if the wheel falls back."""
  theta, w, phi, v = x
  out = stance(np.array([theta, phi, w, v]), p)
  if out is None:
    return None
  pre, lands, t, work, clearance = out
  post, delta = impact(pre, lands, p)
  return np.array([post[0], post[2], post[1], post[3]]), {
    "lands": lands,
    "time_s": t,
    "delta_rad": delta,
    "hip_work_J": work,
    "pre_rate": pre[2],
    "phi_pre": pre[1],
    "theta_pre": pre[0],
    "clearance_m": clearance,
  }


def fixed_point(p: HybridParams, rate0: float = 3.0, tol: float = 1e-9, iters: int = 40, x0=None):
  """(x*, Floquet multipliers) of the one-step map (the left / right steps are mirror images, so
  the eight-step cycle is this step four times per wheel): Newton on P(x) - x with a
  finite-difference Jacobian, from x0 or else the rigid-law guess theta = -delta / 2,
  phi = c theta at rate rate0."""
  p.check()
  if x0 is None:
    th = -2 * p.alpha / (2 + p.lead_gain)
    x0 = [th, rate0, p.lead_gain * th, p.lead_gain * rate0]
  x = np.array(x0, float)
  for _ in range(iters):
    px = step_map(x, p)
    if px is None:
      raise ValueError("no cycle: the wheel falls back from this state; raise the impulse or the rate")
    f = px[0] - x
    jac = np.empty((4, 4))
    for j in range(4):
      e = np.zeros(4)
      e[j] = 1e-6 * max(1.0, abs(x[j]))
      nxt = step_map(x + e, p)
      if nxt is None:
        raise ValueError("no cycle: the wheel falls back near this state")
      jac[:, j] = (nxt[0] - px[0]) / e[j]
    dx = np.linalg.lstsq(jac - np.eye(4), -f, rcond=None)[0]
    x = x + dx
    if np.max(np.abs(dx)) < tol:
      return x, np.linalg.eigvals(jac)
  raise RuntimeError("fixed point did not converge")


def cycle(p: HybridParams, x, contacts: int = 8) -> list[dict]:
  """`contacts` steps from post-impact state x: which wheel stands and which lands, each wheel's
  rotation so far, the inner hip angle (right wheel minus left) at touchdown, speed, hip work."""
  steps, side, turned = [], "left", {"left": 0.0, "right": 0.0}
  for k in range(contacts):
    nxt, rec = step_map(x, p)
    other = "right" if side == "left" else "left"
    turned[side] += rec["theta_pre"] - x[0]
    turned[other] += rec["theta_pre"] - x[0] + (rec["phi_pre"] - x[2])
    landing = other if rec["lands"] == "other" else side
    steps.append(
      {
        "contact": k + 1,
        "stance": side,
        "lands": landing,
        "time_s": rec["time_s"],
        "delta_deg": math.degrees(rec["delta_rad"]),
        "speed_m_s": 2 * p.length_m * math.sin(rec["delta_rad"] / 2) / rec["time_s"],
        "hip_deg_at_touchdown": math.degrees(rec["phi_pre"] if side == "left" else -rec["phi_pre"]),
        "hip_work_J": rec["hip_work_J"],
        "pre_rate_rad_s": rec["pre_rate"],
        "airborne_clearance_min_m": rec["clearance_m"],
        "left_turned_deg": math.degrees(turned["left"]),
        "right_turned_deg": math.degrees(turned["right"]),
      }
    )
    side, x = landing, nxt
  return steps


def report(p: HybridParams, rate0: float = 3.0, x0=None) -> dict:
  """The limit cycle's summary and its eight contacts; x0, a fixed point already found (e.g. by
  `impulse_for_pre_rate`), saves the Newton iterations."""
  x, mult = fixed_point(p, rate0, x0=x0)
  steps = cycle(p, x)
  return {
    "fixed_point": {
      "theta_deg": math.degrees(x[0]),
      "rate_post_rad_s": x[1],
      "phi_deg": math.degrees(x[2]),
      "phi_rate": x[3],
    },
    "floquet_multipliers_abs": sorted(np.abs(mult).tolist()),
    "stable": bool(np.all(np.abs(mult) < 1)),
    "alternates": all(s["lands"] != s["stance"] for s in steps),
    "left_turned_deg_per_8": steps[-1]["left_turned_deg"],
    "right_turned_deg_per_8": steps[-1]["right_turned_deg"],
    "max_hip_deg": max(abs(s["hip_deg_at_touchdown"]) for s in steps),
    "speed_m_s": float(np.mean([s["speed_m_s"] for s in steps])),
    "steps": steps,
  }


def impulse_for_pre_rate(
  p: HybridParams, rate: float, bracket=(0.006, 0.012), tol: float = 1e-4
) -> tuple[float, np.ndarray]:
  """(J, x*): the extension impulse whose limit cycle has pre-impact rate `rate` (the paper's
  measured 3.1 rad/s), by the secant method on the cycle's pre-impact rate (it rises with J)."""

  def pre_rate(j, x0=None):  # each solve starts from the last cycle found
    q = replace(p, impulse=j)
    x, _ = fixed_point(q, x0=x0)
    return step_map(x, q)[1]["pre_rate"] - rate, x

  (j0, j1) = bracket
  f0, x = pre_rate(j0)
  f1, x = pre_rate(j1, x)
  for _ in range(30):
    j2 = j1 - f1 * (j1 - j0) / (f1 - f0)
    j0, f0 = j1, f1
    j1 = max(j2, 1e-6)
    f1, x = pre_rate(j1, x)
    if abs(f1) < tol:
      return j1, x
  raise RuntimeError(f"no impulse found for a pre-impact rate of {rate} rad/s")


def cost_of_transport(p: HybridParams, steps: list[dict]) -> float:
  """Positive work per step (the extension's J theta'-, as in the paper, plus the hip's
  positive work) over m g times the distance the axle travels."""
  work = sum(p.impulse * s["pre_rate_rad_s"] + max(s["hip_work_J"], 0.0) for s in steps)
  dist = sum(2 * p.length_m * math.sin(math.radians(s["delta_deg"]) / 2) for s in steps)
  return work / (p.mass_kg * G * dist)
