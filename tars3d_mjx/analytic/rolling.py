"""The powered rimless wheel of the paper's Sec. III-B, from its equations.

Stance: an inverted pendulum about the contact spoke, theta from the vertical,
    theta'' = (g / l) sin(theta)            (+ tau / (m l^2) with the hip-torque assist)
passing from -alpha to +alpha, where 2 alpha is the angle between spokes. Impact: angular
momentum about the new contact gives theta'+ = theta'- cos(2 alpha). The stance leg's
extension just before impact adds J / (m l^2) to the rate. All rates in rad/s, SI units.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
import math

import numpy as np

from tars3d_mjx import constants as c

G = c.GRAVITY_M_S2


@dataclass(frozen=True)
class WheelParams:
  mass_kg: float = c.TOTAL_MASS_KG  # paper
  length_m: float = c.PAPER_LEG_LENGTH_M  # paper: spoke = foot-arc radius
  spokes: int = 8  # paper: 2 alpha = 45 deg
  pre_impact_rate: float = 3.1  # paper: measured theta'- (rad/s)
  hip_torque_nm: float = 0.0  # assist torque over the stance (reduced model: on the stance wheel)
  extension_speed_m_s: float = c.SHANK_SPEED_M_S  # paper: telescopic shank speed

  @property
  def alpha(self) -> float:
    return math.pi / self.spokes  # half the inter-spoke angle

  def check(self) -> "WheelParams":
    for name in ("mass_kg", "length_m", "pre_impact_rate", "extension_speed_m_s"):
      if not getattr(self, name) > 0:
        raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
    if self.spokes < 3:
      raise ValueError(f"spokes must be >= 3, got {self.spokes}")
    return self


def min_rate(p: WheelParams) -> float:
  """theta'_min = sqrt(2 g / l (1 - cos alpha)): the slowest post-impact rate that vaults."""
  return math.sqrt(2 * G / p.length_m * (1 - math.cos(p.alpha)))


def collision(rate_pre: float, p: WheelParams) -> float:
  return rate_pre * math.cos(2 * p.alpha)


def steady_impulse(rate_star: float, p: WheelParams) -> float:
  """J* = m l^2 theta'* (1 - cos 2a) / cos 2a  (N m s): the impulse that holds theta'+ fixed."""
  c = math.cos(2 * p.alpha)
  return p.mass_kg * p.length_m**2 * rate_star * (1 - c) / c


def extension(impulse: float, rate_pre: float, p: WheelParams) -> float:
  """Delta l ~ J / (2 m l theta'-)  (m): the paper's leg-extension estimate."""
  return impulse / (2 * p.mass_kg * p.length_m * rate_pre)


def cost_of_transport(impulse: float, rate_star: float, p: WheelParams) -> float:
  """CoT = J theta' / (m g 2 l sin alpha): the paper's printed formula."""
  return impulse * rate_star / (p.mass_kg * G * 2 * p.length_m * math.sin(p.alpha))


def stance_rate_at_end(rate_start: float, p: WheelParams) -> float | None:
  """theta' at +alpha after a stance started at -alpha with rate_start, in closed form from
  energy (gravity is symmetric, the assist adds tau * 2 alpha); None if it falls back."""
  inertia = p.mass_kg * p.length_m**2
  top = rate_start**2 - 2 * G / p.length_m * (1 - math.cos(p.alpha)) + 2 * p.hip_torque_nm * p.alpha / inertia
  if top <= 0:
    return None
  return math.sqrt(rate_start**2 + 2 * p.hip_torque_nm * 2 * p.alpha / inertia)


def return_map(rate_post: float, impulse: float, p: WheelParams) -> float | None:
  """Poincare map on the post-impact rate: stance, extension impulse, impact."""
  end = stance_rate_at_end(rate_post, p)
  if end is None:
    return None
  return collision(end + impulse / (p.mass_kg * p.length_m**2), p)


def fixed_point(impulse: float, p: WheelParams, tol: float = 1e-12) -> tuple[float, float]:
  """(theta'* post-impact, map derivative there). Without assist the map is affine,
  P(w) = c (w + J / m l^2), so w* = c J / (m l^2 (1 - c)) and P' = c = cos 2 alpha."""
  c = math.cos(2 * p.alpha)
  inertia = p.mass_kg * p.length_m**2
  if p.hip_torque_nm == 0.0:
    return c * impulse / (inertia * (1 - c)), c
  w = c * impulse / (inertia * (1 - c)) + 1.0
  for _ in range(200):  # Newton on P(w) - w with a numerical slope
    f = return_map(w, impulse, p)
    if f is None:
      raise ValueError("no gait: the wheel falls back before the top at this impulse")
    h = 1e-6 * max(1.0, w)
    slope = (return_map(w + h, impulse, p) - f) / h
    step = (f - w) / (slope - 1)
    w -= step
    if abs(step) < tol:
      return w, slope
  raise RuntimeError("fixed point did not converge")


def simulate_stance(rate_start: float, p: WheelParams, dt: float = 1e-5):
  """RK4 integration of the stance from -alpha until +alpha (or fall-back).

  Returns (t [n], theta [n], rate [n]); used to check the closed forms and the step time.
  """
  inertia = p.mass_kg * p.length_m**2
  acc = lambda th: G / p.length_m * math.sin(th) + p.hip_torque_nm / inertia
  t, th, w = 0.0, -p.alpha, rate_start
  ts, ths, ws = [t], [th], [w]
  while th < p.alpha and w > 0 and t < 10.0:
    k1t, k1w = w, acc(th)
    k2t, k2w = w + 0.5 * dt * k1w, acc(th + 0.5 * dt * k1t)
    k3t, k3w = w + 0.5 * dt * k2w, acc(th + 0.5 * dt * k2t)
    k4t, k4w = w + dt * k3w, acc(th + dt * k3t)
    th += dt / 6 * (k1t + 2 * k2t + 2 * k3t + k4t)
    w += dt / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
    t += dt
    ts.append(t), ths.append(th), ws.append(w)
  if th > p.alpha:  # end exactly at +alpha: interpolate the last step (error ~ dt^2)
    f = (p.alpha - ths[-2]) / (ths[-1] - ths[-2])
    ts[-1], ths[-1], ws[-1] = ts[-2] + f * dt, p.alpha, ws[-2] + f * (ws[-1] - ws[-2])
  return np.array(ts), np.array(ths), np.array(ws)


def stance_energy(theta, rate, p: WheelParams):
  """E = 1/2 m l^2 theta'^2 + m g l cos(theta)  (J), constant in a passive stance."""
  return 0.5 * p.mass_kg * p.length_m**2 * np.asarray(rate) ** 2 + p.mass_kg * G * p.length_m * np.cos(theta)


def brute_force_steady_rate(impulse: float, p: WheelParams, rate0: float, steps: int = 200) -> float:
  """Post-impact rate after `steps` simulated steps (RK4 stance + impulse + impact)."""
  w = rate0
  for _ in range(steps):
    _, _, rates = simulate_stance(w, p, dt=2e-5)
    if rates[-1] <= 0:
      raise ValueError("the simulated wheel fell back")
    w = collision(rates[-1] + impulse / (p.mass_kg * p.length_m**2), p)
  return w


def report(p: WheelParams) -> dict:
  """Every derived quantity at the paper's hardware parameters, and the printed comparison."""
  p.check()
  w_pre = p.pre_impact_rate
  j_star = steady_impulse(w_pre, p)  # theta'* read as the measured rate, as the paper does
  dl = extension(j_star, w_pre, p)
  w_post, slope = fixed_point(j_star, p)
  derived = {
    "alpha_deg": math.degrees(p.alpha),
    "min_rate_rad_s": min_rate(p),
    "post_impact_rate_rad_s": collision(w_pre, p),
    "steady_impulse_Nms": j_star,
    "extension_mm": dl * 1e3,
    "actuation_window_ms": dl / p.extension_speed_m_s * 1e3,
    "speed_m_s": p.length_m * w_pre,
    "cot": cost_of_transport(j_star, w_pre, p),
    "fixed_point_rate_rad_s": w_post,
    "map_derivative": slope,
    "feasible": collision(w_pre, p) > min_rate(p) or p.hip_torque_nm > 0,
  }
  # Readings that would give the printed numbers (see docs in `comparison`).
  half = WheelParams(**{**asdict(p), "spokes": 2 * p.spokes})
  j_half = steady_impulse(w_pre, half)
  comparison = [
    {
      "quantity": "extension_mm",
      "printed": 5.0,
      "from_equation": dl * 1e3,
      "follows": abs(dl * 1e3 - 5.0) < 0.5,
      "assumption": f"with cos(alpha) in place of cos(2 alpha) (a 22.5 deg collision angle) "
      f"Delta l = {extension(j_half, w_pre, p) * 1e3:.2f} mm",
    },
    {
      "quantity": "actuation_window_ms",
      "printed": 30.0,
      "from_equation": 5.0 / 78.0 * 1e3,
      "follows": False,
      "assumption": "5 mm at 78 mm/s takes 64 ms; 30 ms needs 2.3 mm, or 167 mm/s",
    },
    {
      "quantity": "speed_m_s",
      "printed": 0.51,
      "from_equation": p.length_m * w_pre,
      "follows": abs(p.length_m * w_pre - 0.51) < 0.02,
      "assumption": f"v = l theta' needs theta' = {0.51 / p.length_m:.2f} rad/s, not the measured 3.1",
    },
    {
      "quantity": "cot",
      "printed": 0.145,
      "from_equation": cost_of_transport(j_star, w_pre, p),
      "follows": abs(cost_of_transport(j_star, w_pre, p) - 0.145) < 0.01,
      "assumption": f"at theta' = 0.51 / l the formula gives "
      f"{cost_of_transport(steady_impulse(0.51 / p.length_m, p), 0.51 / p.length_m, p):.3f}; "
      "no single reading found that gives 0.145",
    },
    {
      "quantity": "feasibility",
      "printed": "rolls",
      "from_equation": f"theta'+ = {collision(w_pre, p):.2f} < theta'_min = {min_rate(p):.2f} rad/s",
      "follows": derived["feasible"],
      "assumption": "the measured 3.1 rad/s cannot vault passively; the hip-torque assist the paper adds must supply the rest",
    },
  ]
  return {"params": asdict(p), "derived": derived, "readings": readings(p), "comparison": comparison}


PRINTED = {"extension_mm": 5.0, "speed_m_s": 0.51, "cot": 0.145}


def reading(rate_star: float, p: WheelParams) -> dict:
  """J*, Delta l, v and CoT with theta'* = rate_star and theta'- = the measured pre-impact rate.

  The reading is self-consistent when the return map's fixed point under J* is rate_star and
  the rate just before impact there, rate_star + J* / (m l^2) (the stance is symmetric), is
  the measured theta'-.
  """
  j = steady_impulse(rate_star, p)
  w_post, _ = fixed_point(j, p)
  pre = w_post + j / (p.mass_kg * p.length_m**2)
  return {
    "theta_star_rad_s": rate_star,
    "steady_impulse_Nms": j,
    "extension_mm": extension(j, p.pre_impact_rate, p) * 1e3,
    "speed_m_s": p.length_m * rate_star,
    "cot": cost_of_transport(j, rate_star, p),
    "fixed_point_pre_impact_rad_s": pre,
    "self_consistent": bool(abs(w_post - rate_star) < 1e-9 and abs(pre - p.pre_impact_rate) < 1e-9),
  }


def readings(p: WheelParams) -> dict:
  """theta'* in the paper's steady-state equations read two ways.

  `measured_rate`: theta'* = the measured theta'- (3.1 rad/s), as the printed numbers are
  computed here; the cycle this J* sustains then reaches 3.1 / cos 2 alpha before impact, not 3.1.
  `post_impact`: theta'* is the steady post-impact rate, theta'- cos 2 alpha, the reading the
  derivation states (theta'+ fixed by J*); it is self-consistent: J* = m l^2 (theta'- - theta'+).
  Neither reading gives the printed 5 mm, 0.51 m/s and CoT 0.145: `printed_follow` names the
  nearer reading per printed quantity.
  """
  p = replace(p, hip_torque_nm=0.0).check()  # the paper's steady state has no hip assist
  out = {
    "measured_rate": reading(p.pre_impact_rate, p),
    "post_impact": reading(collision(p.pre_impact_rate, p), p),
  }
  follow = {}
  for q, printed in PRINTED.items():
    errs = {name: abs(out[name][q] / printed - 1) for name in ("measured_rate", "post_impact")}
    best = min(errs, key=errs.get)
    follow[q] = {"printed": printed, "nearer": best, "relative_error": errs[best], "within_10pct": errs[best] < 0.1}
  out["printed_follow"] = follow
  return out
