"""The simplest walking model (Garcia, Chatterjee, Ruina, Coleman 1998) and the step-to-step
energy balance of the paper's Sec. III-A.

Point-mass hip, massless legs of length L, slope gamma, time in units of sqrt(L / g):
    theta'' = sin(theta - gamma)
    phi''   = sin(phi) (theta'^2 - cos(theta - gamma)) + sin(theta - gamma)
Heel strike at phi = 2 theta (theta < 0, the swing leg ahead); the legs swap and
    theta+ = -theta-, phi+ = -2 theta-, theta'+ = cos(2 theta-) theta'-,
    phi'+ = cos(2 theta-) (1 - cos(2 theta-)) theta'-.
A period-one gait is a fixed point of the map on (theta, theta') just after heel strike.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate, optimize

from tars3d_mjx import constants as c

G = c.GRAVITY_M_S2
# Garcia et al. 1998, Table / text: the stable long-period gait at gamma = 0.009.
GARCIA_GAMMA = 0.009
GARCIA_FIXED_POINT = (0.20031090049483, -0.19983247291764)


def _rhs(t, y, gamma):
  th, thd, ph, phd = y
  thdd = math.sin(th - gamma)
  phdd = math.sin(ph) * (thd**2 - math.cos(th - gamma)) + thdd
  return [thd, thdd, phd, phdd]


def step(state, gamma: float, t_max: float = 8.0):
  """One step from just after heel strike (theta, theta'); returns (next state, step time)
  or (None, None) if the walker falls (no heel strike with theta < 0)."""
  pre, t_e = strike_state(state, gamma, t_max)
  if pre is None:
    return None, None
  th_m, thd_m = pre
  return (-th_m, math.cos(2 * th_m) * thd_m), t_e


def strike_state(state, gamma: float, t_max: float = 8.0):
  """(theta-, theta'-) just before the next heel strike from just after one, and the step time
  (scaled); (None, None) if the walker falls."""
  th, thd = state
  y0 = [th, thd, 2 * th, (1 - math.cos(2 * th)) * thd]

  def strike(t, y, gamma):
    return y[2] - 2 * y[0]

  def fell(t, y, gamma):
    return abs(y[0]) - math.pi / 2

  fell.terminal = True
  sol = integrate.solve_ivp(
    _rhs, (0.0, t_max), y0, args=(gamma,), events=(strike, fell), rtol=1e-11, atol=1e-12, dense_output=True
  )
  # The first zero of phi - 2 theta, at t = 0, and the swing leg passing the stance leg near
  # theta = 0 (foot scuffing, ignored as in the model) are not heel strikes.
  for t_e, y_e in zip(sol.t_events[0], sol.y_events[0]):
    if t_e > 1e-3 and y_e[0] < -0.02:
      return (float(y_e[0]), float(y_e[1])), float(t_e)
  return None, None


def fixed_point(gamma: float, guess=GARCIA_FIXED_POINT):
  """Period-one gait (theta*, theta'*) and its step time (scaled) at slope gamma."""

  def residual(x):
    nxt, _ = step(x, gamma)
    if nxt is None:
      return [1.0, 1.0]
    return [nxt[0] - x[0], nxt[1] - x[1]]

  x, info, ok, msg = optimize.fsolve(residual, guess, full_output=True, xtol=1e-12)
  if ok != 1:
    raise RuntimeError(f"no period-one gait found at gamma={gamma}: {msg}")
  _, period = step(x, gamma)
  return (float(x[0]), float(x[1])), period


def jacobian_eigenvalues(gamma: float, x) -> np.ndarray:
  """Eigenvalues of the step map's Jacobian at x (|lambda| < 1: stable)."""
  h = 1e-7
  base = np.array(step(x, gamma)[0])
  cols = []
  for i in range(2):
    dx = np.array(x, float)
    dx[i] += h
    cols.append((np.array(step(dx, gamma)[0]) - base) / h)
  return np.linalg.eigvals(np.array(cols).T)


def continuation(gammas, start_gamma: float = GARCIA_GAMMA, start=GARCIA_FIXED_POINT):
  """Fixed points along `gammas` (sorted away from start_gamma), each seeded by its neighbour.
  Returns a list of dicts: gamma, theta, theta_dot, step_time (scaled)."""
  out = []
  gammas = sorted(gammas, key=lambda g: abs(g - start_gamma))
  seeds = {start_gamma: start}
  for g in gammas:
    nearest = min(seeds, key=lambda s: abs(s - g))
    (th, thd), period = fixed_point(g, seeds[nearest])
    seeds[g] = (th, thd)
    out.append({"gamma": g, "theta": th, "theta_dot": thd, "step_time": period})
  return sorted(out, key=lambda r: r["gamma"])


def energy_change(mass_kg: float, v_pre_m_s: float, theta_rad: float) -> float:
  """Delta E = -1/2 m v-^2 (1 - cos 2 theta) (J), the heel-strike loss the paper prints."""
  return -0.5 * mass_kg * v_pre_m_s**2 * (1 - math.cos(2 * theta_rad))


def heel_strike_audit(gamma: float, leg_m: float, mass_kg: float, x=None) -> dict:
  """The heel-strike loss of the period-one gait at slope gamma, three ways (J per step).

  The paper's Delta E = -1/2 m v-^2 (1 - cos 2 theta) names v-, the CoM (hip) speed just before
  impact: here L |theta'-| from the simulated step, where a reading with the mean walking speed
  understates it. The model's own loss follows from its impact map: the hip keeps only
  cos(2 theta) of its speed, so Delta E = -1/2 m v-^2 (1 - cos^2 2 theta) = -1/2 m v-^2 sin^2 2 theta,
  about twice the printed factor at small angles. On a periodic gait gravity returns exactly
  the model's loss each step, m g (2 L sin theta) sin gamma, which checks it.
  """
  if x is None:
    x, _ = fixed_point(gamma)
  pre, t_step = strike_state(x, gamma)
  if pre is None:
    raise ValueError(f"the walker falls from {x} at gamma={gamma}")
  th_m, thd_m = pre
  scale = math.sqrt(G * leg_m)  # scaled rate -> hip speed (m/s)
  v_pre = abs(thd_m) * scale
  mean = dimensional({"theta": x[0], "step_time": t_step}, leg_m)["speed_m_s"]
  c2 = math.cos(2 * th_m)
  return {
    "theta_pre_rad": th_m,
    "v_pre_m_s": v_pre,
    "mean_speed_m_s": mean,
    "paper_formula_v_pre_J": energy_change(mass_kg, v_pre, th_m),
    "paper_formula_mean_speed_J": energy_change(mass_kg, mean, th_m),
    "model_exact_J": -0.5 * mass_kg * v_pre**2 * (1 - c2**2),
    "gravity_work_per_step_J": -mass_kg * G * 2 * leg_m * math.sin(abs(th_m)) * math.sin(gamma),
    "exact_over_paper_factor": (1 - c2**2) / (1 - c2),
  }


def dimensional(row: dict, leg_m: float) -> dict:
  """Step length (m), step time (s) and speed (m/s) of a scaled gait for legs of leg_m."""
  step_len = 2 * leg_m * math.sin(row["theta"])
  step_s = row["step_time"] * math.sqrt(leg_m / G)
  return {"step_length_m": step_len, "step_time_s": step_s, "speed_m_s": step_len / step_s}


def design_search(
  target_step_m: float = 0.035, target_speed_m_s: float = 0.18, legs_m=(0.108, c.PAPER_LEG_LENGTH_M, 0.134), gammas=None
) -> dict:
  """The slope and leg length whose period-one gait is closest to the paper's 35 mm at 0.18 m/s
  (relative error summed over step length and speed). The walker's step time is fixed near
  3.8 sqrt(L/g), so both targets cannot be met at once with these legs: the closest is returned."""
  gammas = gammas if gammas is not None else np.geomspace(0.0015, 0.015, 10)
  rows = continuation(list(gammas))
  best = None
  for leg in legs_m:
    for r in rows:
      d = dimensional(r, leg)
      err = abs(d["step_length_m"] / target_step_m - 1) + abs(d["speed_m_s"] / target_speed_m_s - 1)
      if best is None or err < best["error"]:
        best = {"error": err, "leg_m": leg, **r, **d}
  # Speed the point-foot walker reaches at the target step on the central leg length.
  return {
    "target_step_m": target_step_m,
    "target_speed_m_s": target_speed_m_s,
    "closest": best,
    "exists": best["error"] < 0.05,
  }


# ---------------------------------------------------------------- curved feet and level ground
def curved_foot_impact_angle(theta_rad: float, leg_m: float, foot_radius_m: float) -> float:
  """Half the turn of the hip's velocity at heel strike for circular feet.

  A foot arc of radius R on a leg of length L has its centre L - R from the hip. Rolling, the hip
  moves at right angles to the line from the contact (below the arc centre) to the hip, which
  leans phi from vertical: tan(phi) = (L - R) sin(theta) / ((L - R) cos(theta) + R). At double
  support the two lines lean +-phi, so the velocity turns by 2 phi (point feet: phi = theta;
  R = L, TARS3D's arcs centred on the axle: phi = 0, no loss).
  """
  if not 0 <= foot_radius_m <= leg_m:
    raise ValueError(f"foot radius must be in [0, leg length {leg_m}] m, got {foot_radius_m}")
  d = leg_m - foot_radius_m
  return math.atan2(d * math.sin(theta_rad), d * math.cos(theta_rad) + foot_radius_m)


def curved_foot_energy_change(
  mass_kg: float, v_pre_m_s: float, theta_rad: float, leg_m: float, foot_radius_m: float
) -> float:
  """The paper's Delta E = -1/2 m v^2 (1 - cos 2 angle) with the curved-foot impact angle."""
  return energy_change(mass_kg, v_pre_m_s, curved_foot_impact_angle(theta_rad, leg_m, foot_radius_m))


def level_ground_equivalent(mass_kg: float, step_m: float, energy_loss_j: float) -> dict:
  """Asano's level-ground walking: the stance-leg lengthening must return the heel-strike loss
  each step, the work gravity does on a virtual slope gamma: m g step sin(gamma) = |Delta E|."""
  loss = abs(energy_loss_j)
  return {
    "work_per_step_J": loss,
    "virtual_slope_rad": math.asin(min(1.0, loss / (mass_kg * G * step_m))),
    # the same work as a lift of the CoM by a stance-leg extension: dl = |dE| / (m g)
    "extension_m": loss / (mass_kg * G),
  }


def curved_foot_design(
  step_m: float = 0.035,
  speed_m_s: float = 0.18,
  leg_m: float = c.PAPER_LEG_LENGTH_M,
  foot_radius_m: float = c.PAPER_LEG_LENGTH_M,
  mass_kg: float = c.TOTAL_MASS_KG,
) -> dict:
  """The paper's 35 mm at 0.18 m/s with curved feet: the step's impact loss and level-ground
  work, and whether a passive swing (half a pendulum period, pi sqrt(L/g)) is fast enough."""
  theta = math.asin(step_m / (2 * leg_m))
  loss = curved_foot_energy_change(mass_kg, speed_m_s, theta, leg_m, foot_radius_m)
  passive_s = math.pi * math.sqrt(leg_m / G)
  needed_s = step_m / speed_m_s
  return {
    "theta_rad": theta,
    "impact_angle_rad": curved_foot_impact_angle(theta, leg_m, foot_radius_m),
    "energy_change_J": loss,
    **level_ground_equivalent(mass_kg, step_m, loss),
    "passive_swing_s": passive_s,
    "needed_step_s": needed_s,
    "passive_speed_m_s": step_m / passive_s,
    "passive_swing_fast_enough": passive_s <= needed_s,
  }
