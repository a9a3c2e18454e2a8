"""The gait a rollout shows, from what can be seen of it: base path and heading, the turn of the
legs about the axle, hip angles and which legs' feet touch the ground.

Legs along the axle: L1 outer-left, L2 inner-left, L3 inner-right, L4 outer-right (indices 0-3).
The labels, in the order they are tested:
  fallen      the episode ended in a fall
  roll        a full turn or more about the axle, moving forward (rimless-wheel rolling)
  hop         flight phases: every foot off the ground for a tenth of the time or more
  rock        a large rate about the axle but no turn and no progress (rocking in place)
  stuck       no progress and no rocking
  asymmetric  one outer hip nearly still while the other swings (one side upright)
  pacing      support alternating between the diagonal pairs (L1+L3, L2+L4)
  walk        support alternating between two sets of legs (the outer and inner pairs of the
              compass gait, or the two outer legs with the inner ones hovering)
  other       moving, with none of these patterns
`performed_modes` labels each moment instead, with the mode its pose performs (walk, roll or
between: `modes.performed`), which times a transform policy's switches (`modes.transitions`).
numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

LABELS = ("fallen", "roll", "hop", "rock", "stuck", "asymmetric", "pacing", "walk", "other")
LEG_NAMES = ("L1", "L2", "L3", "L4")
# Candidate pairs of alternating supports: (name, legs of A, legs of B).
SUPPORTS = (
  ("outer/inner pairs", (0, 3), (1, 2)),
  ("outer legs", (0,), (3,)),
  ("inner legs", (1,), (2,)),
  ("diagonal pairs", (0, 2), (1, 3)),
)
ROLL_MIN_TURNS = 1.0
MOVING_M_S = 0.02
HOP_MIN_FLIGHT = 0.1
ROCK_MIN_RATE_RAD_S = 1.5
ASYMMETRY_RATIO = 4.0
MIN_SWITCH_HZ = 0.5
HOVER_MAX_CONTACT = 0.05


@dataclass(frozen=True)
class Trajectory:
  """One rollout, a row per control step."""

  dt: float
  centre: np.ndarray  # [T, 3] axle centre, world (m)
  yaw: np.ndarray  # [T] heading (rad)
  pitch: np.ndarray  # [T] turn of L1 about the axle (rad)
  hips: np.ndarray  # [T, 3] hip angles: outer left, inner, outer right (rad)
  contacts: np.ndarray  # [T, 4] bool: each leg's feet touching the ground
  fallen: np.ndarray  # [T] bool: the termination rules ended the episode here
  power_w: np.ndarray | None = None  # [T] positive mechanical power of the actuators (W)
  mass_kg: float = 0.99
  target_dir: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0]))


@dataclass(frozen=True)
class GaitReport:
  label: str  # one of LABELS
  speed_m_s: float  # mean speed toward the target
  cost_of_transport: float | None  # mechanical, where power is known
  heading_drift_deg: float
  axle_turns: float  # net turns about the axle (signed, forward positive)
  flight_fraction: float  # share of steps with no foot on the ground
  support: str  # the alternating supports found ("outer/inner pairs", ...), or ""
  switches_hz: float  # support changes per second
  stride_s: float | None  # time for both supports once (two switches)
  hovering: tuple  # legs that (almost) never touch the ground
  contact_sequence: str  # the first single-support phases, e.g. "L1+L4 | L2+L3 | L1+L4"


def _switches(contacts: np.ndarray, a: tuple, b: tuple) -> tuple[int, list[str]]:
  """Changes between single support on A and single support on B (double support and flight
  in between are skipped), with the sequence of phases."""
  on_a, on_b = contacts[:, list(a)].any(axis=1), contacts[:, list(b)].any(axis=1)
  phase = np.where(on_a & ~on_b, 1, np.where(on_b & ~on_a, 2, 0))
  phases = [p for p in phase if p]
  runs = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
  names = {1: "+".join(LEG_NAMES[i] for i in a), 2: "+".join(LEG_NAMES[i] for i in b)}
  return max(len(runs) - 1, 0), [names[p] for p in runs]


def _exactness(contacts: np.ndarray, a: tuple, b: tuple) -> float:
  """Share of the steps with a foot down whose contacts are exactly the legs of A or of B."""
  mask = lambda legs: np.isin(np.arange(4), legs)
  down = contacts.any(axis=1)
  exact = (contacts == mask(a)).all(axis=1) | (contacts == mask(b)).all(axis=1)
  return float(exact[down].mean()) if down.any() else 0.0


def classify(traj: Trajectory) -> GaitReport:
  """The gait label of a trajectory, with its speed, cost, drift, turns and contact pattern."""
  t_total = traj.dt * max(len(traj.yaw) - 1, 1)
  disp = traj.centre[-1, :2] - traj.centre[0, :2]
  speed = float(disp @ np.asarray(traj.target_dir, float) / t_total)
  distance = float(np.linalg.norm(disp))
  drift = float(np.degrees(np.unwrap(traj.yaw)[-1] - np.unwrap(traj.yaw)[0]))
  pitch = np.unwrap(traj.pitch)
  turns = float((pitch[-1] - pitch[0]) / (2 * math.pi))
  rate_rms = float(np.sqrt(np.mean(np.square(np.diff(pitch) / traj.dt)))) if len(pitch) > 1 else 0.0
  contacts = np.asarray(traj.contacts, bool)
  flight = float(np.mean(~contacts.any(axis=1)))
  cot = None
  if traj.power_w is not None and distance > 1e-3:
    cot = float(np.sum(np.maximum(traj.power_w, 0.0)) * traj.dt / (traj.mass_kg * 9.81 * distance))
  per_leg = contacts.mean(axis=0)
  hovering = tuple(LEG_NAMES[i] for i in range(4) if per_leg[i] <= HOVER_MAX_CONTACT)
  # The supports that alternate most, weighted by how exactly they are the legs on the ground
  # (diagonal pacing also alternates the two outer legs, but never with one outer leg alone).
  best = max(SUPPORTS, key=lambda s: _switches(contacts, s[1], s[2])[0] * (0.1 + _exactness(contacts, s[1], s[2])))
  n_switch, sequence = _switches(contacts, best[1], best[2])
  switches_hz = n_switch / t_total
  outer_left, outer_right = np.std(traj.hips[:, 0]), np.std(traj.hips[:, 2])

  def report(label, support=""):
    return GaitReport(
      label=label,
      speed_m_s=speed,
      cost_of_transport=cot,
      heading_drift_deg=drift,
      axle_turns=turns,
      flight_fraction=flight,
      support=support,
      switches_hz=switches_hz if support else 0.0,
      stride_s=2 * t_total / (n_switch + 1) if support and n_switch else None,  # two support phases
      hovering=hovering,
      contact_sequence=" | ".join(sequence[:8]) if support else "",
    )

  if np.asarray(traj.fallen, bool).any():
    return report("fallen")
  if abs(turns) >= ROLL_MIN_TURNS and speed > MOVING_M_S:
    return report("roll")
  if flight >= HOP_MIN_FLIGHT and speed > MOVING_M_S:
    return report("hop")
  if abs(speed) < 2.5 * MOVING_M_S and rate_rms >= ROCK_MIN_RATE_RAD_S:
    return report("rock")
  if abs(speed) < MOVING_M_S:
    return report("stuck")
  swinging, still = max(outer_left, outer_right), min(outer_left, outer_right)
  if swinging > 0.05 and swinging > ASYMMETRY_RATIO * max(still, 1e-3):
    return report("asymmetric")
  if switches_hz >= MIN_SWITCH_HZ:
    return report("pacing" if best[0] == "diagonal pairs" else "walk", best[0])
  return report("other")


def performed_modes(traj: Trajectory) -> np.ndarray:
  """[T] the mode each step's pose performs: modes.WALK, modes.ROLL or modes.BETWEEN (mid-fold)."""
  from tars3d_mjx import modes

  return modes.performed(np, np.asarray(traj.hips))


def foot_legs(mj_model) -> np.ndarray:
  """[ngeom] the leg (0-3) each foot geom belongs to, -1 for other geoms (names foot_<i>_...)."""
  import mujoco

  legs = np.full(mj_model.ngeom, -1)
  for g in range(mj_model.ngeom):
    name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
    if name.startswith("foot_"):
      legs[g] = int(name.split("_")[1]) - 1
  return legs


def leg_contacts(geom_pairs: np.ndarray, dist: np.ndarray, legs: np.ndarray) -> np.ndarray:
  """[..., 4] bool from contact candidates [..., ncon, 2] and their distances [..., ncon]: a
  leg touches where one of its foot geoms is in a candidate at distance <= 0."""
  active = dist <= 0.0
  out = np.zeros(geom_pairs.shape[:-2] + (4,), bool)
  for leg in range(4):
    mine = (legs[geom_pairs[..., 0]] == leg) | (legs[geom_pairs[..., 1]] == leg)
    out[..., leg] = (mine & active).any(axis=-1)
  return out


def trajectories_from_mjx(env, states: list) -> list[Trajectory]:
  """One Trajectory per env of a batched MJX rollout (a list of Brax states, one per step)."""
  import jax

  data = jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *[s.pipeline_state for s in states])
  return trajectories_from_data(env, data, np.stack([np.asarray(s.done) for s in states]) > 0)


def trajectories_from_data(env, data, fallen) -> list[Trajectory]:
  """One Trajectory per env from MJX data stacked over steps and envs [T, E, ...] and the
  fallen flags [T, E]."""
  import jax

  kin = jax.vmap(jax.vmap(env.kinematics))(data)
  fallen = np.asarray(fallen, bool)
  legs = foot_legs(env.mj_model)
  contacts = leg_contacts(np.asarray(data.contact.geom), np.asarray(data.contact.dist), legs)
  hips = np.asarray(data.qpos)[..., np.asarray(env.qpos_index)[:3]]
  direction = np.asarray(env.task_spec.target_dir)
  return [
    Trajectory(
      dt=env.dt,
      centre=np.asarray(kin.centre)[:, i],
      yaw=np.asarray(kin.yaw)[:, i],
      pitch=np.asarray(kin.pitch)[:, i],
      hips=hips[:, i],
      contacts=contacts[:, i],
      fallen=fallen[:, i],
      target_dir=direction,
    )
    for i in range(fallen.shape[1])
  ]
