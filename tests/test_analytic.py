"""The closed forms with values worked by hand, the Poincare map against brute force, energy
conservation, and the simplest walking model's published fixed point."""

import math

import numpy as np
import pytest

from tars3d_mjx import cli
from tars3d_mjx.analytic import hybrid_roll, rolling, walking

P = rolling.WheelParams()  # m = 0.99 kg, l = 0.124 m, 2 alpha = 45 deg, theta'- = 3.1 rad/s


def test_closed_forms_by_hand():
  # theta'_min = sqrt(2 * 9.81 / 0.124 * (1 - cos 22.5 deg)) = sqrt(158.23 * 0.076120) = 3.4705
  assert rolling.min_rate(P) == pytest.approx(3.4705, abs=1e-3)
  # theta'+ = 3.1 * cos 45 deg = 2.1920
  assert rolling.collision(3.1, P) == pytest.approx(2.1920, abs=1e-4)
  # J* = 0.99 * 0.124^2 * 3.1 * (1 - 0.70711) / 0.70711 = 0.015222 * 3.1 * 0.41421 = 0.019546
  j = rolling.steady_impulse(3.1, P)
  assert j == pytest.approx(0.019546, abs=1e-6)
  # Delta l = 0.019546 / (2 * 0.99 * 0.124 * 3.1) = 0.019546 / 0.76111 = 25.68 mm (paper: ~5 mm)
  assert rolling.extension(j, 3.1, P) == pytest.approx(0.02568, abs=1e-5)
  # CoT = 0.019546 * 3.1 / (0.99 * 9.81 * 2 * 0.124 * sin 22.5 deg) = 0.060593 / 0.92171 = 0.0657
  assert rolling.cost_of_transport(j, 3.1, P) == pytest.approx(0.0657, abs=1e-4)
  # v = l theta' = 0.124 * 3.1 = 0.3844 m/s (paper: 0.51)
  assert rolling.report(P)["derived"]["speed_m_s"] == pytest.approx(0.3844)


def test_fixed_point_equals_brute_force():
  for p in (rolling.WheelParams(), rolling.WheelParams(hip_torque_nm=0.02)):
    j = rolling.steady_impulse(4.0, rolling.WheelParams())  # an impulse that sustains ~4 rad/s
    w_star, slope = rolling.fixed_point(j, p)
    assert abs(slope) < 1  # stable
    brute = rolling.brute_force_steady_rate(j, p, rate0=w_star * 1.15, steps=80)
    assert brute == pytest.approx(w_star, rel=1e-6)
  # Without assist the fixed point is the rate the impulse was sized for, with P' = cos 45 deg.
  w_star, slope = rolling.fixed_point(rolling.steady_impulse(4.0, P), P)
  assert w_star == pytest.approx(4.0) and slope == pytest.approx(math.cos(math.pi / 4))


def test_stance_energy_conserved():
  t, th, w = rolling.simulate_stance(4.0, P, dt=1e-4)
  e = rolling.stance_energy(th, w, P)
  assert th[-1] >= P.alpha and np.max(np.abs(e - e[0])) / e[0] < 1e-6
  # Symmetric stance: leaves +alpha at the rate it entered -alpha.
  assert w[-1] == pytest.approx(4.0, abs=1e-3)
  # Below theta'_min it falls back before the top.
  assert rolling.stance_rate_at_end(3.0, P) is None
  assert rolling.simulate_stance(3.0, P)[2][-1] <= 0


def test_hybrid_impact_map_by_hand():
  # I_w -> 0: the paper's map. delta = 45 deg, theta'- = 3.1: theta'+ = 3.1 cos 45 = 2.1920.
  p = hybrid_roll.HybridParams(wheel_inertia=1e-12)
  post, delta = hybrid_roll.impact(np.array([math.radians(22.5), 0.0, 3.1, 0.0]), "other", p)
  assert delta == pytest.approx(math.radians(45)) and post[2] == pytest.approx(2.1920, abs=1e-4)
  # With inertia: m l^2 = 0.99 * 0.124^2 = 0.0152222; I_w = 0.0037; theta'- = 3, landing wheel at
  # 3 + 1 = 4 rad/s, delta = 30 deg: (0.0152222 * 0.866025 * 3 + 0.0037 * 4) / 0.0189222
  # = (0.039549 + 0.0148) / 0.0189222 = 2.8722.
  p = hybrid_roll.HybridParams()
  post, delta = hybrid_roll.impact(np.array([math.radians(15), math.radians(15), 3.0, 1.0]), "other", p)
  assert post[2] == pytest.approx(2.8722, abs=1e-4)
  assert post[0] == pytest.approx(-math.radians(15)) and post[1] == pytest.approx(-math.radians(15))
  assert post[3] == pytest.approx(3.0 - post[2])  # the lifting wheel keeps its 3 rad/s


def test_hybrid_stance_conserves_energy_without_hip_torque():
  p = hybrid_roll.HybridParams(hip_kp=0.0, hip_kd=0.0, lead_gain=0.5)
  ml2 = p.mass_kg * p.length_m**2

  def energy(th, phi, w, v):
    return (
      0.5 * (ml2 + p.wheel_inertia) * w**2
      + 0.5 * p.wheel_inertia * (w + v) ** 2
      + p.mass_kg * 9.81 * p.length_m * math.cos(th)
    )

  start = np.array([-0.3, 0.2, 3.0, 0.5])  # airborne wheel ahead and turning forward
  pre, lands, t, work, _ = hybrid_roll.stance(start, p)
  assert lands == "other" and work == 0.0 and t > 0
  assert energy(*pre) == pytest.approx(energy(*start), rel=1e-6)


def test_hybrid_eight_step_cycle():
  # The limit cycle at J = 0.01 N m s: a fixed point of the step map, stable, and its eight
  # contacts alternate left / right, turn each wheel 360 deg, and keep the inner hip near
  # +-c theta_c, far inside +-150 deg.
  p = hybrid_roll.HybridParams(impulse=0.01)
  x, mult = hybrid_roll.fixed_point(p)
  assert np.allclose(hybrid_roll.step_map(x, p)[0], x, atol=1e-7)
  assert np.max(np.abs(mult)) < 1
  steps = hybrid_roll.cycle(p, x)
  assert [s["stance"] for s in steps] == ["left", "right"] * 4
  assert all(s["lands"] != s["stance"] for s in steps)
  assert steps[-1]["left_turned_deg"] == pytest.approx(360.0, abs=1e-6)
  assert steps[-1]["right_turned_deg"] == pytest.approx(360.0, abs=1e-6)
  theta_c = math.degrees(2 * p.alpha / (2 + p.lead_gain))  # the rigid-law contact angle, 18 deg
  assert all(abs(abs(s["hip_deg_at_touchdown"]) - p.lead_gain * theta_c) < 1.0 for s in steps)
  # The airborne wheel's nearest spoke never dips below the ground (phi keeps theta's sign).
  assert min(s["airborne_clearance_min_m"] for s in steps) > -1e-4
  # Brute force: from a perturbed start the map itself settles on the same cycle.
  y = x + np.array([0.0, 0.3, 0.02, 0.0])
  for _ in range(80):
    y = hybrid_roll.step_map(y, p)[0]
  assert np.allclose(y, x, atol=1e-3)


def test_simplest_walker_published_fixed_point():
  (th, thd), period = walking.fixed_point(walking.GARCIA_GAMMA)
  assert th == pytest.approx(walking.GARCIA_FIXED_POINT[0], abs=1e-7)
  assert thd == pytest.approx(walking.GARCIA_FIXED_POINT[1], abs=1e-7)
  # Garcia et al.: the long-period gait is stable, eigenvalues -0.19 +- 0.58 i.
  eig = walking.jacobian_eigenvalues(walking.GARCIA_GAMMA, (th, thd))
  assert np.all(np.abs(eig) < 1) and np.abs(eig[0]) == pytest.approx(0.61, abs=0.03)
  # Continuation to small slopes follows theta* ~ gamma^(1/3) (Garcia's asymptotics).
  rows = walking.continuation([0.002, 0.004, 0.009])
  ratio = rows[0]["theta"] / rows[2]["theta"]
  assert ratio == pytest.approx((0.002 / 0.009) ** (1 / 3), rel=0.03)


def test_energy_balance_and_design_search():
  # Delta E = -1/2 * 1 * 0.2^2 * (1 - cos 0.4) = -0.02 * 0.078939 = -1.5788e-3 J
  assert walking.energy_change(1.0, 0.2, 0.2) == pytest.approx(-1.5788e-3, rel=1e-4)
  out = walking.design_search(gammas=[0.003, 0.005, 0.009])
  assert out["exists"] is False  # step time ~3.9 sqrt(L/g) caps the speed near 0.1 m/s
  assert out["closest"]["speed_m_s"] < 0.15


def test_cli_analytic(tmp_path, capsys):
  assert cli.main(["analytic", "roll", "--json", str(tmp_path / "r.json")]) == 0
  out = capsys.readouterr().out
  assert "extension_mm" in out and "no" in out and "hybrid cycle" in out
  import json

  hybrid = json.loads((tmp_path / "r.json").read_text())["hybrid_cycle"]
  assert hybrid["alternates"] and hybrid["steps"][0]["pre_rate_rad_s"] == pytest.approx(3.1, abs=1e-3)
  readings = json.loads((tmp_path / "r.json").read_text())["readings"]
  assert set(readings) == {"measured_rate", "post_impact", "printed_follow"}
  assert "post_impact" in out and "theta'* read two ways" in out
  with pytest.raises(SystemExit, match="^tars3d analytic: mass_kg must be > 0, got -1.0$"):
    cli.main(["analytic", "roll", "--mass", "-1"])


def test_theta_star_two_readings_by_hand():
  # m l^2 = 0.99 * 0.124^2 = 0.01522224; cos 45 = 0.70710678; (1 - c) / c = 0.41421356.
  # measured: theta* = 3.1 -> J* = 0.01522224 * 3.1 * 0.41421356 = 0.0195463 N m s,
  #   dl = J* / (2 * 0.99 * 0.124 * 3.1) = 0.0195463 / 0.761112 = 25.681 mm, v = 0.3844, and the
  #   cycle it sustains reaches 3.1 + J* / m l^2 = 3.1 / c = 4.3841 before impact, not 3.1.
  # post-impact: theta* = 3.1 c = 2.1920310 -> J* = m l^2 (3.1 - 2.192031) = 0.0138213, dl = 18.159 mm,
  #   v = 0.124 * 2.192031 = 0.27181, and the pre-impact rate is back at 3.1.
  r = rolling.readings(P)
  meas, post = r["measured_rate"], r["post_impact"]
  assert meas["steady_impulse_Nms"] == pytest.approx(0.0195463, rel=1e-5)
  assert meas["extension_mm"] == pytest.approx(25.681, abs=1e-3) and meas["speed_m_s"] == pytest.approx(0.3844)
  assert meas["fixed_point_pre_impact_rad_s"] == pytest.approx(4.3841, abs=1e-4) and not meas["self_consistent"]
  assert post["theta_star_rad_s"] == pytest.approx(2.1920310, abs=1e-7)
  assert post["steady_impulse_Nms"] == pytest.approx(0.0138213, rel=1e-5)
  assert post["extension_mm"] == pytest.approx(18.159, abs=1e-3) and post["speed_m_s"] == pytest.approx(
    0.27181, abs=1e-5
  )
  assert post["fixed_point_pre_impact_rad_s"] == pytest.approx(3.1) and post["self_consistent"]
  # CoT ratio post / measured = (J_post theta_post) / (J_meas theta_meas) = c * c = 0.5
  assert post["cot"] / meas["cot"] == pytest.approx(0.5)
  follow = r["printed_follow"]
  assert follow["speed_m_s"]["nearer"] == "measured_rate" and not follow["speed_m_s"]["within_10pct"]
  assert not any(f["within_10pct"] for f in follow.values())  # neither reading gives the printed numbers


def test_heel_strike_loss_at_the_pre_impact_speed():
  # Garcia's gait at gamma = 0.009: the model's loss (the hip keeps cos 2 theta of its speed) is
  # exactly the work gravity does per step; the paper's (1 - cos 2 theta) factor gives about half.
  a = walking.heel_strike_audit(0.009, 0.124, 0.99)
  assert a["model_exact_J"] == pytest.approx(a["gravity_work_per_step_J"], rel=1e-6)
  c2 = math.cos(2 * a["theta_pre_rad"])
  assert a["paper_formula_v_pre_J"] == pytest.approx(a["model_exact_J"] / (1 + c2), rel=1e-9)
  assert a["exact_over_paper_factor"] == pytest.approx(1 + c2) and 1.9 < a["exact_over_paper_factor"] < 2
  # v- = |theta'-| sqrt(g L) is above the mean speed (the hip is fastest at heel strike)
  assert a["v_pre_m_s"] > 2 * a["mean_speed_m_s"]
  assert a["paper_formula_mean_speed_J"] == pytest.approx(
    walking.energy_change(0.99, a["mean_speed_m_s"], a["theta_pre_rad"])
  )


def test_curved_feet_by_hand():
  # Point feet: the impact angle is the leg angle. Feet centred on the hip (TARS3D): no turn.
  assert walking.curved_foot_impact_angle(0.2, 0.124, 0.0) == pytest.approx(0.2)
  assert walking.curved_foot_impact_angle(0.2, 0.124, 0.124) == 0.0
  # R = L/2: tan(phi) = 0.5 sin 0.2 / (0.5 cos 0.2 + 0.5) = 0.099335 / 0.990033 = 0.100335 -> 0.1
  assert walking.curved_foot_impact_angle(0.2, 1.0, 0.5) == pytest.approx(0.1, abs=1e-12)
  with pytest.raises(ValueError, match="foot radius"):
    walking.curved_foot_impact_angle(0.2, 0.124, 0.2)
  # 35 mm on 0.124 m legs: theta = asin(0.035 / 0.248) = asin(0.141129) = 0.141602; point feet at 0.18 m/s lose
  # 1/2 * 0.99 * 0.0324 * (1 - cos 0.283204) = 0.016038 * 0.039834 = 6.389e-4 J per step,
  # which a 6.388e-4 / (0.99 * 9.81) = 0.0658 mm stance-leg extension would return.
  d = walking.curved_foot_design(foot_radius_m=0.0)
  assert d["theta_rad"] == pytest.approx(0.141602, abs=1e-6)
  assert d["energy_change_J"] == pytest.approx(-6.388e-4, rel=1e-3)
  assert d["extension_m"] == pytest.approx(6.578e-5, rel=1e-3)
  # A passive swing takes pi sqrt(0.124 / 9.81) = 0.3532 s: 35 mm in it is 0.099 m/s, not 0.18.
  tars = walking.curved_foot_design()
  assert tars["energy_change_J"] == 0.0 and tars["passive_swing_s"] == pytest.approx(0.3532, abs=1e-4)
  assert tars["passive_speed_m_s"] == pytest.approx(0.0991, abs=1e-4) and not tars["passive_swing_fast_enough"]


# ---------------------------------------------------------------- the round-foot walker
def test_round_foot_walker_reduces_to_garcia_at_point_feet():
  from tars3d_mjx.analytic import round_foot as rf

  (th, thd), t = rf.fixed_point(0.0, 0.009, rf.garcia_seed())
  # Garcia et al. 1998 at gamma = 0.009: theta* = 0.200311, theta'* = -0.199832 (their signs;
  # this module measures theta the other way round), step time 3.88, |lambda| = 0.589.
  assert th == pytest.approx(-0.20031090, abs=1e-7) and thd == pytest.approx(0.19983247, abs=1e-7)
  assert t == pytest.approx(3.8825, abs=1e-3)
  assert np.abs(rf.eigenvalues(0.0, 0.009, (th, thd))) == pytest.approx([0.5891, 0.5891], abs=1e-3)


def test_round_foot_impact_map_by_hand():
  from tars3d_mjx.analytic import round_foot as rf

  th, thd = 0.2, 1.0
  # R = 0: theta'+ = cos(2 * 0.2) = 0.921061; the old stance foot leaves at -theta'+ cos 2 theta.
  th_p, thd_p, ps_p, psd_p = rf.impact(th, thd, 0.0)
  assert (th_p, ps_p) == (-0.2, -0.2)
  assert thd_p == pytest.approx(math.cos(0.4)) and psd_p == pytest.approx(-(math.cos(0.4) ** 2))
  # R/L = 0.5, theta = 0.2: [0.25 + 0.5 cos 0.2 + 0.25 cos 0.4] / [0.5 + 0.5 cos 0.2]
  # = (0.25 + 0.490033 + 0.230265) / 0.990033 = 0.980067 (less loss than point feet).
  assert rf.impact(th, thd, 0.5)[1] == pytest.approx(0.980067, abs=1e-6)
  # Nearly a wheel: no loss.
  assert rf.impact(th, thd, 0.999999)[1] == pytest.approx(1.0, abs=1e-5)
  with pytest.raises(ValueError, match=r"R/L = 1.2 out of range; valid: 0 <= R/L < 1"):
    rf.step((-0.2, 0.2), 1.2, 0.0)


def test_round_foot_stance_conserves_energy_on_level_ground():
  from scipy import integrate

  from tars3d_mjx.analytic import round_foot as rf

  rho = 0.6

  def energy(y):  # per unit mass, g = L = 1: 1/2 d2 theta'^2 + hip height
    th, thd = y[0], y[1]
    d2 = rho**2 + (1 - rho) ** 2 + 2 * rho * (1 - rho) * math.cos(th)
    return 0.5 * d2 * thd**2 + rho + (1 - rho) * math.cos(th)

  sol = integrate.solve_ivp(rf._rhs, (0, 2.0), [-0.3, 0.8, 0.3, 0.0], args=(rho, 0.0), rtol=1e-11, atol=1e-12)
  e = [energy(y) for y in sol.y.T]
  assert max(e) - min(e) < 1e-6
  assert sol.y[0, -1] > 0.3  # it rolled over the top
