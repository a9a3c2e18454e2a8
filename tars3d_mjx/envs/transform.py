"""`transform`: one policy that walks, rolls and switches between the two on command.

All hips are free (no lock): to roll, the policy itself folds the outer hips to 90 deg, which
makes each side an 8-spoke rimless wheel, and unfolds them to walk. The observation gains the
mode command (`modes.COMMAND_LAYOUT`: +1 roll / -1 walk, and that mode's target speed); the
command changes at random times within an episode, or follows a fixed schedule
(`command.schedule`, e.g. "walk:5,roll:5": the walk-then-roll curriculum, and the evaluation's
walk -> roll -> walk -> roll).

Reward: the base terms, with the mode deciding three of them.
  progress    paid in both modes, up to the commanded mode's target speed, and (with
              command.progress_in_mode, the default) only while the pose performs the
              commanded mode: rolling on under a walk command earns nothing
  up          walk: the mean leg axis upright (the walk env's); roll: the axle horizontal (roll's)
  spin        the turn about the axle, paid in roll mode only
  mode        1 while the pose performs the commanded mode (`modes.performed`), 0 mid-fold
  wrong_mode  1 while it performs the other mode (a cost, scale < 0): staying a wheel under a
              walk command is no longer a safe way to collect the alive reward
  transition  a one-off bonus when the commanded mode is first reached after a change
  fold        shaping toward the commanded pose (the `fold` of rewards.mode_terms): how far the outer hips
              have come to the commanded mode's threshold, 1 from there on
Termination, valid in both modes: the axle low or tipped (both), and the mean leg axis past
acos(termination.min_up_proj) only while walk is commanded and the pose walks, and not within
`command.grace_s` of a change (unfolding from a roll starts with the legs at any angle).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from tars3d_mjx import constants as c
from tars3d_mjx import modes, rewards
from tars3d_mjx import observation as obs_lib
from tars3d_mjx.envs.base import Tars3dEnv, default_config

FIRST_MODES = ("random",) + modes.MODES


def transform_config():
  cfg = default_config()
  cfg.command = {
    # "" switches at random times (hold_s); "walk:5,roll:5,...": that schedule, then its last mode.
    "schedule": "",
    "first_mode": "random",  # the episode's first command and starting pose: random, walk or roll
    "hold_s": (3.0, 6.0),  # seconds between random command changes, drawn uniformly
    "walk_speed_m_s": 0.25,  # the walk env's progress cap
    "roll_speed_m_s": 0.5,  # the paper's roll speed
    "grace_s": 2.0,  # after a change, the walk's leg-axis termination waits this long
    # Progress pays only while the pose performs the commanded mode. Off, rolling on under a
    # walk command still earns the walk's capped progress, which makes staying folded a safe
    # way to collect it.
    "progress_in_mode": True,
  }
  cfg.reward.scales.spin = 0.1
  cfg.reward.scales.mode = 0.5
  cfg.reward.scales.wrong_mode = -0.5
  cfg.reward.scales.transition = 20.0
  cfg.reward.scales.fold = 0.5
  return cfg


class Transform(Tars3dEnv):
  """Walk and roll on command, folding and unfolding the outer hips in between."""

  UP_KIND = "legs"  # the observation's up_proj; the reward's `up` follows the mode
  REWARD_TERMS = rewards.TERM_NAMES + rewards.MODE_TERM_NAMES
  OWN_SPEED_CAP = True  # progress counts up to the commanded mode's speed

  def __init__(self, config=None, overrides=None):
    super().__init__(config, overrides)
    cmd = self._config.command
    if cmd.first_mode not in FIRST_MODES:
      raise ValueError(f"command.first_mode {cmd.first_mode!r}; valid: {', '.join(FIRST_MODES)}")
    low, high = (float(x) for x in cmd.hold_s)
    if not 0 < low <= high:
      raise ValueError(f"command.hold_s = {tuple(cmd.hold_s)} must be (low, high) seconds with 0 < low <= high")
    for key in ("walk_speed_m_s", "roll_speed_m_s", "grace_s"):
      if not cmd[key] >= 0:
        raise ValueError(f"command.{key} = {cmd[key]} must be >= 0")
    self._hold_steps = (round(low / self._dt), round(high / self._dt))
    self._speeds = jnp.array([cmd.walk_speed_m_s, cmd.roll_speed_m_s])
    self._grace_steps = round(cmd.grace_s / self._dt)
    if cmd.schedule:
      schedule = modes.parse_schedule(cmd.schedule)
      ends = jnp.cumsum(jnp.array([round(s / self._dt) for _, s in schedule]))
      self._schedule = (jnp.array([modes.MODES.index(m) for m, _ in schedule]), ends)
    else:
      self._schedule = None
    self._poses = jnp.array([c.STAND_HIPS_RAD, c.ROLL_HIPS_RAD])

  @classmethod
  def default_config(cls):
    return transform_config()

  @property
  def observation_layout(self) -> tuple:
    return obs_lib.OBS_LAYOUT + modes.COMMAND_LAYOUT

  @property
  def task_spec(self):
    import dataclasses

    import numpy as np

    return dataclasses.replace(super().task_spec, command_speeds_m_s=np.asarray(self._speeds))

  # ------------------------------------------------------------------ the command
  def _first_mode(self, rng):
    first = self._config.command.first_mode
    if self._schedule is not None:
      return self._schedule[0][0]
    if first == "random":
      return jax.random.bernoulli(rng).astype(jnp.int32)
    return jnp.int32(modes.MODES.index(first))

  def _hold(self, rng):
    return jax.random.randint(rng, (), self._hold_steps[0], self._hold_steps[1] + 1)

  def _command_reset(self, rng) -> dict:
    k_mode, k_hold, k_next = jax.random.split(rng, 3)
    mode = self._first_mode(k_mode)
    return {
      "first_mode": mode,
      "mode": mode,
      "command_t": jnp.int32(0),  # control steps since the episode started
      "changed_t": jnp.int32(0),  # the step of the last change
      "next_change": self._hold(k_hold),
      "reached": jnp.bool_(True),  # the commanded mode reached since the last change
      "command_rng": k_next,
    }

  def _command_step(self, info: dict, fresh) -> dict:
    info = dict(info)
    rng, k_hold = jax.random.split(info["command_rng"])
    t = jnp.where(fresh, 0, info["command_t"] + 1)
    mode = jnp.where(fresh, info["first_mode"], info["mode"])
    changed_t = jnp.where(fresh, 0, info["changed_t"])
    next_change = jnp.where(fresh, self._hold(k_hold), info["next_change"])
    reached = jnp.where(fresh, True, info["reached"])
    if self._schedule is None:
      change = t >= next_change
      new_mode = 1 - mode
      next_change = jnp.where(change, t + self._hold(jax.random.fold_in(k_hold, 1)), next_change)
    else:
      labels, ends = self._schedule
      new_mode = labels[jnp.minimum(jnp.sum(t >= ends), len(ends) - 1)]
      change = new_mode != mode
    info.update(
      command_t=t,
      mode=jnp.where(change, new_mode, mode),
      changed_t=jnp.where(change, t, changed_t),
      next_change=next_change,
      reached=jnp.where(change, False, reached),
      command_rng=rng,
    )
    return info

  def command(self, info):
    """(mode index, target speed m/s) of the command in `info`."""
    return info["mode"], self._speeds[info["mode"]]

  def _command_obs(self, info):
    mode, speed = self.command(info)
    return modes.command_vector(jnp, mode, speed)

  def _initial_joints(self, rng):
    """The first command's pose: standing for walk, folded for roll."""
    hips = self._poses[self._command_reset(rng)["mode"]]
    return jnp.concatenate([hips, jnp.zeros(len(c.SLIDE_JOINTS))])

  # ------------------------------------------------------------------ reward and termination
  def _hips(self, data):
    return data.qpos[self._qpos_idx[: len(c.HIP_JOINTS)]]

  def _performed(self, data):
    return modes.performed(jnp, self._hips(data))

  def _reward_terms(self, inputs: dict, data, kin, info):
    mode, speed = self.command(info)
    roll = mode == modes.ROLL
    inputs = dict(inputs, progress_cap=speed * self._dt / self._potential_dt)
    up_roll = obs_lib.up_projection_axle(jnp, kin.axle)
    inputs["up_proj"] = jnp.where(roll, up_roll, inputs["up_proj"])
    terms = rewards.terms(**inputs)
    terms["spin"] = jnp.where(roll, terms["spin"], 0.0)
    hips = self._hips(data)
    performed = modes.performed(jnp, hips)
    if self._config.command.progress_in_mode:
      terms["progress"] = jnp.where(performed == mode, terms["progress"], 0.0)
    terms.update(rewards.mode_terms(performed=performed, commanded=mode, reached_before=info["reached"], hips=hips))
    info = dict(info, reached=info["reached"] | (performed == mode))
    return terms, info

  def _terminated(self, kin, data, info):
    t = self._config.termination
    low = kin.centre[2] < t.min_axle_height_m + self._ground_offset()
    tipped = jnp.abs(kin.roll) > jnp.radians(t.max_axle_tilt_deg)
    settled = info["command_t"] - info["changed_t"] >= self._grace_steps
    walking = (info["mode"] == modes.WALK) & (self._performed(data) == modes.WALK) & settled
    over = walking & (self._up_projection(kin) < t.min_up_proj)
    return low | tipped | over
