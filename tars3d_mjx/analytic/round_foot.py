"""The simplest walking model with round feet: the dynamic curved-foot compass walker.

Garcia et al.'s walker (point-mass hip M, massless legs of length L, infinitesimal foot masses,
slope gamma), with each leg ending in a circular sole of radius R whose centre sits L - R below
the hip. R = 0 is Garcia's point-foot model; R = L is a wheel (the hip rides at constant height
and heel strike costs nothing). TARS3D's foot arcs are centred on the axle (R = L = 0.124 m);
extending the stance leg's foot frame by s moves the arc centre s below the axle, so the
walking leg is this model with L = R + s.

Units: g = L = 1 (time in sqrt(L / g)); rho = R / L. Coordinates (slope frame, x downhill):
theta is the stance leg's angle from the slope normal, positive with the hip ahead of the
sole's centre; psi the swing leg's absolute angle, positive with its foot ahead of the hip.
Rolling without slip puts the hip at (R theta + (L - R) sin theta, R + (L - R) cos theta).

Stance (Lagrange, with d2(theta) = distance contact -> hip, squared):
    d2 = R^2 + (L - R)^2 + 2 R (L - R) cos theta
    theta'' = [ (L - R) sin theta cos gamma + (R + (L - R) cos theta) sin gamma
                + R (L - R) sin theta theta'^2 ] / d2
Swing (a pendulum hanging from the accelerating hip):
    psi'' = (g_vec - hip'') . (cos psi, sin psi),   g_vec = (sin gamma, -cos gamma)
Heel strike when the swing sole touches: psi = theta (> 0). The hip's angular momentum about
the new contact point is conserved, the legs swap:
    theta+ = -theta-,   theta'+ = theta'- [R^2 + 2 R (L - R) cos theta + (L - R)^2 cos 2 theta] / d2
and the new swing foot (at rest on the floor before) keeps zero angular momentum about the hip.
At R = 0 this is theta'+ = cos(2 theta) theta'-, Garcia's map; at R = L it is theta'+ = theta'-.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate, optimize

from tars3d_mjx import constants as c
from tars3d_mjx.analytic import walking

G = c.GRAVITY_M_S2


def _stance_acc(th, thd, rho, gamma):
  e = 1.0 - rho
  d2 = rho**2 + e**2 + 2 * rho * e * math.cos(th)
  return (
    e * math.sin(th) * math.cos(gamma) + (rho + e * math.cos(th)) * math.sin(gamma) + rho * e * math.sin(th) * thd**2
  ) / d2


def _rhs(t, y, rho, gamma):
  th, thd, ps, psd = y
  e = 1.0 - rho
  thdd = _stance_acc(th, thd, rho, gamma)
  a = rho + e * math.cos(th)
  hx = thdd * a - thd**2 * e * math.sin(th)
  hy = -thdd * e * math.sin(th) - thd**2 * e * math.cos(th)
  psdd = (math.sin(gamma) - hx) * math.cos(ps) + (-math.cos(gamma) - hy) * math.sin(ps)
  return [thd, thdd, psd, psdd]


def impact(th, thd, rho):
  """(theta+, theta'+, psi+, psi'+) just after a heel strike at stance angle th (> 0)."""
  e = 1.0 - rho
  d2 = rho**2 + e**2 + 2 * rho * e * math.cos(th)
  thd_p = thd * (rho**2 + 2 * rho * e * math.cos(th) + e**2 * math.cos(2 * th)) / d2
  return tuple(initial_state(-th, thd_p, rho))


def initial_state(th, thd, rho):
  """Full state just after heel strike from the map's coordinates (theta+, theta'+): the new
  swing leg is the old stance foot, behind the hip (psi+ = -theta- = theta+), and leaves with
  zero angular momentum of its foot mass about the hip."""
  e = 1.0 - rho
  vx, vy = thd * (rho + e * math.cos(th)), -thd * e * math.sin(th)
  rx, ry = math.sin(th), -math.cos(th)
  return [th, thd, th, -(rx * vy - ry * vx)]


def step(state, rho: float, gamma: float, t_max: float = 8.0):
  """One step of the map on (theta+, theta'+); (next state, scaled step time), or (None, None)
  when the walker falls back or over."""
  if not 0.0 <= rho < 1.0:
    raise ValueError(f"foot radius ratio R/L = {rho} out of range; valid: 0 <= R/L < 1 (R = L is a wheel)")
  y0 = initial_state(state[0], state[1], rho)

  def strike(t, y, rho, gamma):
    return y[2] - y[0]

  def fell(t, y, rho, gamma):
    return abs(y[0]) - math.pi / 2

  fell.terminal = True

  def stalled(t, y, rho, gamma):  # rolled back: the stance leg returns past its start
    return y[0] - (state[0] - 1e-3)

  stalled.terminal = True
  stalled.direction = -1
  sol = integrate.solve_ivp(
    _rhs, (0.0, t_max), y0, args=(rho, gamma), events=(strike, fell, stalled), rtol=1e-10, atol=1e-12
  )
  for t_e, y_e in zip(sol.t_events[0], sol.y_events[0]):
    if t_e > 1e-3 and y_e[0] > 0.02:  # not the start, not the scuff at mid-stance
      th_p, thd_p, _, _ = impact(y_e[0], y_e[1], rho)
      return (th_p, thd_p), float(t_e)
  return None, None


def fixed_point(rho: float, gamma: float, guess):
  """Period-one gait (theta+, theta'+) and its scaled step time."""

  def residual(x):
    nxt, _ = step(x, rho, gamma)
    return [1.0, 1.0] if nxt is None else [nxt[0] - x[0], nxt[1] - x[1]]

  x, _, ok, msg = optimize.fsolve(residual, guess, full_output=True, xtol=1e-11)
  if ok != 1 or step(x, rho, gamma)[0] is None:
    raise RuntimeError(f"no period-one gait at R/L={rho}, gamma={gamma}: {msg}")
  return (float(x[0]), float(x[1])), step(x, rho, gamma)[1]


def eigenvalues(rho: float, gamma: float, x) -> np.ndarray:
  h = 1e-7
  base = np.array(step(x, rho, gamma)[0])
  cols = []
  for i in range(2):
    dx = np.array(x, float)
    dx[i] += h
    cols.append((np.array(step(dx, rho, gamma)[0]) - base) / h)
  return np.linalg.eigvals(np.array(cols).T)


def point_foot_seed(gamma: float):
  """Garcia's period-one gait at slope gamma (continued from his published one at 0.009), in
  this module's signs."""
  ladder = [float(g) for g in np.geomspace(walking.GARCIA_GAMMA, gamma, 16)] if gamma > 0 else [gamma]
  ladder[-1] = gamma
  row = min(walking.continuation(ladder), key=lambda r: abs(r["gamma"] - gamma))
  return -row["theta"], -row["theta_dot"]


def garcia_seed():
  """Garcia's published fixed point at gamma = 0.009 in this module's signs."""
  th, thd = walking.GARCIA_FIXED_POINT
  return -th, -thd


def continuation_in_radius(rhos, gamma: float = walking.GARCIA_GAMMA):
  """Fixed points from point feet (R/L = 0, Garcia's gait at this slope) out to the given foot
  radii, each seeded by the last. Rows: rho, theta, theta_dot, step_time (scaled), |eigenvalues|."""
  seed = point_foot_seed(gamma)
  rows = []
  for rho in sorted(rhos):
    (th, thd), t = fixed_point(rho, gamma, seed)
    seed = (th, thd)
    rows.append(
      {
        "rho": float(rho),
        "gamma": gamma,
        "theta": th,
        "theta_dot": thd,
        "step_time": t,
        "eigenvalue_abs": sorted(float(abs(v)) for v in eigenvalues(rho, gamma, seed)),
      }
    )
  return rows


def dimensional(row: dict, leg_m: float) -> dict:
  """Step length (contact to contact), step time and speed of a scaled gait on a leg of leg_m."""
  rho, th = row["rho"], abs(row["theta"])
  step_m = 2 * leg_m * (rho * th + (1 - rho) * math.sin(th))
  t = row["step_time"] * math.sqrt(leg_m / G)
  return {"step_length_m": step_m, "step_time_s": t, "speed_m_s": step_m / t}


def tars_walk(
  extensions_m=(0.008, 0.016),
  gammas=(0.009, 0.003, 0.001, 0.0003),
  radius_m: float = 0.1242,
  sole_half_span_rad: float = math.radians(22.5),
  steps: int = 45,
):
  """Gaits of TARS3D's walking leg: sole radius `radius_m` about the axle, the stance frame
  extended by s (L = R + s), on a slope or Asano virtual slope gamma; each reached from point
  feet by continuation in R/L. A gait whose heel-strike angle exceeds the sole's half span
  (22.5 deg) would land beyond the end of the 45 deg arc: `fits_sole` says which do."""
  out = []
  for s in extensions_m:
    leg = radius_m + s
    rho_end = radius_m / leg
    for gamma in gammas:
      base = {"extension_m": s, "leg_m": leg, "rho": rho_end, "gamma": gamma}
      try:
        row = continuation_in_radius(list(np.linspace(0.0, rho_end, steps + 1)), gamma)[-1]
      except RuntimeError as e:
        out.append({**base, "error": str(e).splitlines()[0]})
        continue
      out.append({**base, **row, **dimensional(row, leg), "fits_sole": abs(row["theta"]) <= sole_half_span_rad})
  return out
