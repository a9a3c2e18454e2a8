"""`tars3d distill`: the mode expert per command and pose, and DAgger into one transform policy."""

import dataclasses
import pathlib

import jax
import numpy as np
import pytest

from tars3d_mjx import constants as c
from tars3d_mjx import distill, modes, training
from tars3d_mjx import observation as obs_lib
from tars3d_mjx.envs import make_env
from tars3d_mjx.runtime.policy import Policy

REPO = pathlib.Path(__file__).resolve().parents[1]
WALK, ROLL = REPO / "policies/walk.npz", REPO / "policies/roll.npz"
CMD = obs_lib.OBS_SIZE  # the command_roll field: +1 roll, -1 walk
POS = obs_lib.OBS_SLICES["dof_pos"]


def _obs(env, first_mode: str, seed: int) -> np.ndarray:
  env = make_env("transform", {"command.first_mode": first_mode})
  return np.asarray(jax.jit(env.reset)(jax.random.PRNGKey(seed)).obs)


def test_the_mode_expert_acts_as_the_policy_made_for_its_command_and_pose():
  env = make_env("transform")
  walk, roll = Policy.load(WALK), Policy.load(ROLL)
  expert = jax.jit(distill.mode_expert(walk, roll, env))
  spec = env.task_spec
  fold_pose = distill._action_of(np.array(list(c.ROLL_HIPS_RAD) + [0.0] * 4), spec.ctrl_low, spec.ctrl_high)

  walking = _obs(env, "walk", 0)
  assert walking[CMD] == -1
  action, scale = map(np.asarray, expert(walking))
  np.testing.assert_allclose(action, walk.action(walking[:CMD]), atol=1e-5)

  rolling = _obs(env, "roll", 1)  # starts folded: the roll policy drives, the outer hips at the fold
  assert rolling[CMD] == 1
  seen_by_roll = rolling[:CMD].copy()
  seen_by_roll[obs_lib.OBS_SLICES["up_proj"]] = np.cos(rolling[obs_lib.OBS_SLICES["roll"]])
  want = roll.action(seen_by_roll)
  want[list(modes.OUTER_HIPS)] = fold_pose[list(modes.OUTER_HIPS)]
  action, _ = map(np.asarray, expert(rolling))
  np.testing.assert_allclose(action, want, atol=1e-5)
  assert not np.allclose(action, walk.action(rolling[:CMD]), atol=1e-2)

  told_to_roll = walking.copy()  # standing, roll commanded: fold first
  told_to_roll[CMD] = 1
  action, roll_scale = map(np.asarray, expert(told_to_roll))
  np.testing.assert_allclose(action, fold_pose, atol=1e-6)
  assert np.allclose(action[list(modes.OUTER_HIPS)], c.ROLL_OUTER_HIP_RAD / c.HIP_RANGE_RAD, atol=1e-6)
  hips = walking[POS][: len(c.HIP_JOINTS)] * c.HIP_RANGE_RAD
  assert modes.performed(np, hips) == modes.WALK
  # The outer hips' scale outputs under roll are the walk policy's; the others the roll policy's.
  outer = list(modes.OUTER_HIPS)
  np.testing.assert_allclose(roll_scale[outer], scale[outer], atol=1e-5)


def test_distill_checks_its_experts_and_settings():
  with pytest.raises(ValueError, match="rounds = 0 must be >= 1"):
    distill.DistillConfig(rounds=0)
  with pytest.raises(ValueError, match="up_kind 'axle' locking joints \\[0, 2\\]; the walk expert"):
    distill.distill(ROLL, WALK, "unused.npz", distill.DistillConfig(), progress=False)


def test_an_expert_with_an_observation_history_is_refused(tmp_path):
  data = dict(np.load(ROLL))
  frame = data["obs_mean"].shape[0]
  history = tmp_path / "roll_history.npz"
  stacked = {k: np.tile(data[k], 2) for k in ("obs_mean", "obs_std")}
  kernel = np.concatenate([data["layer_0_kernel"], np.zeros_like(data["layer_0_kernel"])])
  np.savez(
    history,
    **{**data, **stacked, "layer_0_kernel": kernel, "obs_size": np.array(2 * frame), "obs_history_steps": np.array(1)},
  )
  with pytest.raises(
    ValueError, match="1 earlier observation\\(s\\); the roll expert reads the current observation alone"
  ):
    distill.distill(WALK, history, "unused.npz", distill.DistillConfig(), progress=False)


@pytest.mark.xdist_group("distill")
def test_dagger_regresses_a_commanded_student_on_the_expert_and_writes_a_policy_file(tmp_path):
  out = tmp_path / "student.npz"
  cfg = distill.DistillConfig(envs=4, seconds=0.3, rounds=2, updates=40, batch=64, eval_episodes=0)
  record = distill.distill(WALK, ROLL, out, cfg, progress=False, log=lambda *_: None)
  rounds = record["rounds"]
  assert [r["beta"] for r in rounds] == [1.0, 0.5]
  assert rounds[1]["samples_total"] == rounds[0]["samples"] + rounds[1]["samples"] > 0
  assert rounds[0]["loss_last"] < 0.7 * rounds[0]["loss_first"]  # a fresh network, then fitted
  assert record["env_steps"] == 2 * 4 * 30 and record["wall_s"] > 0
  student = Policy.load(out)
  assert student.spec.takes_command
  assert np.all(student.kernels[-1][:, 7:] == 0)  # one std per joint, the same in every state
  assert np.all(np.log1p(np.exp(student.biases[-1][7:])) >= cfg.min_std - 1e-6)
  assert len(rounds[-1]["std"]) == 7
  assert [k.shape for k in student.kernels] == [(37, 400), (400, 200), (200, 100), (100, 14)]
  env = make_env("transform")
  tree, record = training.init_from_policy_file(out, env, {})
  assert tree["normalizer_params"]["mean"].shape == (env.policy_observation_size,)
  assert np.all(student.obs_std > 0)


def test_the_student_loss_is_the_action_error_and_its_std_is_one_per_joint():
  import jax.numpy as jnp

  from tars3d_mjx.runtime.policy import network_output

  layers = ((jnp.zeros((3, 14)), jnp.zeros(14)),)
  norm, obs, weight = (jnp.zeros(3), jnp.ones(3)), jnp.zeros((2, 3)), jnp.ones(2)
  loss = float(distill.student_loss(layers, norm, obs, jnp.full((2, 7), 0.5), weight))
  assert loss == pytest.approx(7 * 0.25, rel=1e-5)  # tanh(0) = 0 against 0.5 on every joint
  assert float(distill.student_loss(layers, norm, obs, jnp.zeros((2, 7)), weight)) == 0.0

  # The expert's scale outputs: one joint's std collapsed (-80: ~0), the others softplus^-1(0.3).
  raw = float(np.log(np.expm1(0.3)))
  scales = np.full((5, 7), raw, np.float32)
  scales[:, 2] = -80.0
  std = distill.student_std(scales, min_std=0.05)
  np.testing.assert_allclose(std, [0.3, 0.3, 0.05, 0.3, 0.3, 0.3, 0.3], rtol=1e-5)
  rng = np.random.default_rng(0)
  fitted = ((rng.normal(size=(3, 8)), rng.normal(size=8)), (rng.normal(size=(8, 14)), rng.normal(size=14)))
  constant = distill.with_constant_std(fitted, std)
  obs = rng.normal(size=(4, 3))
  out = network_output(np, obs, np.zeros(3), np.ones(3), constant)
  np.testing.assert_allclose(np.log1p(np.exp(out[:, 7:])), np.broadcast_to(std, (4, 7)), rtol=1e-5)
  np.testing.assert_allclose(
    out[:, :7], network_output(np, obs, np.zeros(3), np.ones(3), fitted)[:, :7]
  )  # the locs kept


def test_the_distill_command_takes_every_setting():
  from tars3d_mjx.cli import build_parser

  args = build_parser().parse_args(["distill", "--rounds", "3", "--min-std", "0.1"])
  fields = [f.name for f in dataclasses.fields(distill.DistillConfig)]
  assert all(hasattr(args, name) for name in fields)
  assert (args.rounds, args.min_std, args.envs) == (3, 0.1, None)
