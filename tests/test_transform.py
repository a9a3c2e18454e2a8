"""The `transform` task: the mode command, its changes, the mode terms, the performed-mode labels
on a scripted fold, and a commanded policy through the runtime."""

import math
import pathlib

from conftest import privileged_policy
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tars3d_mjx
from tars3d_mjx import constants as c
from tars3d_mjx import evaluate, modes, rewards
from tars3d_mjx import observation as obs_lib
from tars3d_mjx.rollout import rollout

REPO = pathlib.Path(__file__).resolve().parents[1]
COMMAND = slice(obs_lib.OBS_SIZE, obs_lib.OBS_SIZE + modes.COMMAND_SIZE)
FOLD_ACTION = (math.pi / 2) / c.HIP_RANGE_RAD  # the action that sends an outer hip to 90 deg


def test_performed_mode_from_the_outer_hips():
  deg = np.radians
  hips = np.array(
    [
      [0.0, 0.3, 0.0],  # standing
      [deg(30), -0.5, deg(-35)],  # mid-stride of a walk
      [deg(90), 0.0, deg(90)],  # the roll pose
      [deg(-80), 0.2, deg(75)],  # folded the other way on one side: still a wheel each side
      [deg(125), deg(-65), deg(-42)],  # the learned walk: one side folded past 90, the other walks
      [deg(60), 0.0, deg(60)],  # half-way: neither side walks nor is a wheel
      [deg(90), 0.0, deg(65)],  # one side a wheel, the other most of the way
    ]
  )
  want = [modes.WALK, modes.WALK, modes.ROLL, modes.ROLL, modes.WALK, modes.BETWEEN, modes.BETWEEN]
  assert modes.performed(np, hips).tolist() == want
  assert np.asarray(modes.performed(jnp, jnp.asarray(hips))).tolist() == want


def test_mode_schedules_parse_and_refuse_bad_input():
  sched = modes.parse_schedule("walk:5, roll:2.5,walk:1")
  assert sched == (("walk", 5.0), ("roll", 2.5), ("walk", 1.0))
  assert [modes.schedule_at(sched, t) for t in (0, 4.99, 5.0, 7.49, 7.5, 100)] == [0, 0, 1, 1, 0, 0]
  for bad, message in (
    ("", "empty mode schedule"),
    ("walk:5,fly:2", r"unknown mode 'fly'.*valid: walk, roll"),
    ("walk", r"'walk' needs a positive duration"),
    ("roll:-1", r"'roll:-1' needs a positive duration"),
    ("roll:x", r"'roll:x' needs a positive duration"),
  ):
    with pytest.raises(ValueError, match=message):
      modes.parse_schedule(bad)


def test_transitions_are_timed_from_the_command_to_a_settled_mode():
  dt = 0.01
  commanded = [0] * 10 + [1] * 40 + [0] * 30
  # walk, then 12 steps mid-fold, a 3-step touch of roll, 2 steps between, then roll (settled
  # from step 10 + 17); back to walk after 5 steps between; then never settled.
  performed = [0] * 10 + [-1] * 12 + [1] * 3 + [-1] * 2 + [1] * 23 + [-1] * 5 + [0] * 25
  out = modes.transitions(commanded, performed, dt, settle_steps=10)
  assert [t["direction"] for t in out] == ["walk->roll", "roll->walk"]
  assert out[0]["step"] == 10 and out[0]["time_s"] == pytest.approx(17 * dt)
  assert out[1]["time_s"] == pytest.approx(5 * dt)
  assert modes.transitions(commanded, [0] * 80, dt)[0]["time_s"] is None  # never rolled


def test_mode_terms_by_hand():
  performed = jnp.array([modes.WALK, modes.BETWEEN, modes.ROLL, modes.ROLL, modes.WALK, modes.WALK])
  commanded = jnp.array([modes.WALK, modes.ROLL, modes.ROLL, modes.ROLL, modes.ROLL, modes.WALK])
  reached_before = jnp.array([True, False, False, True, False, True])
  # Outer hips (deg) that give those labels: walk, mid-fold, rolled, rolled, standing, and the
  # learned walk's pose (policies/walk.npz: the left side folded past 90 deg, L2 hovering).
  deg = jnp.array([[10, 0, -20], [60, 0, 65], [90, 0, 80], [-90, 0, 75], [0, 0, 0], [125, -65, -42]], jnp.float32)
  hips = jnp.radians(deg)
  assert modes.performed(jnp, hips).tolist() == performed.tolist()
  out = rewards.mode_terms(performed=performed, commanded=commanded, reached_before=reached_before, hips=hips)
  assert out["mode"].tolist() == [1, 0, 1, 1, 0, 1]  # nothing mid-fold or in the other mode
  assert out["wrong_mode"].tolist() == [0, 0, 0, 0, 1, 0]  # standing under a roll command
  assert out["transition"].tolist() == [0, 0, 1, 0, 0, 0]  # once, on the step roll is first reached
  # fold, from the less folded hip: walk, (90 - 20) / 36 -> 1; roll, 60 / 72, then 1 past 72 deg;
  # the standing pose under a roll command: 0.
  assert out["fold"].tolist() == pytest.approx([1.0, 60 / 72, 1.0, 1.0, 0.0, 1.0], abs=1e-6)
  walk = rewards._reward_fold(
    modes.fold(jnp, jnp.radians(jnp.array([[90.0, 0, 90], [75, 0, 70], [54, 0, 120], [65, 0, 0]])))[0], modes.WALK
  )
  assert walk.tolist() == pytest.approx([0.0, 20 / 36, 1.0, 1.0], abs=1e-6)  # (90 - 70) / (90 - 54)
  # A per-env progress cap (the commanded mode's speed), in potential units.
  progress = rewards._reward_progress(jnp.array([3.0, 3.0, 3.0]), jnp.zeros(3), jnp.array([1.0, 5.0, 0.0]))
  assert progress.tolist() == [1.0, 3.0, 3.0]


def test_the_command_changes_at_random_times_within_the_hold_range():
  env = tars3d_mjx.make_env("transform", {"command.hold_s": (0.2, 0.4)})
  info = env._command_reset(jax.random.PRNGKey(3))

  def body(info, fresh):
    info = env._command_step(info, fresh)
    return info, (info["mode"], info["command_t"])

  fresh = jnp.zeros(600, bool).at[0].set(True).at[300].set(True)  # two episodes
  _, (mode, t) = jax.jit(lambda i: jax.lax.scan(body, i, fresh))(info)
  mode, t = np.asarray(mode), np.asarray(t)
  assert t[0] == 0 and t[299] == 299 and t[300] == 0  # the clock restarts with an episode
  for episode in (mode[:300], mode[300:]):
    changes = np.flatnonzero(np.diff(episode)) + 1
    gaps = np.diff(np.concatenate([[0], changes]))
    assert len(changes) >= 300 // 40 - 1
    assert gaps.min() >= 20 and gaps.max() <= 41, gaps  # 0.2-0.4 s at 100 Hz
  assert mode[300] == int(info["first_mode"])  # an episode starts in its first mode again


def test_bad_command_config_is_refused():
  for overrides, message in (
    ({"command.first_mode": "fly"}, r"command.first_mode 'fly'; valid: random, walk, roll"),
    ({"command.hold_s": (3.0, 1.0)}, r"command.hold_s = \(3.0, 1.0\)"),
    ({"command.schedule": "walk:5,swim:1"}, r"unknown mode 'swim'"),
    ({"command.roll_speed_m_s": -0.5}, r"command.roll_speed_m_s = -0.5 must be >= 0"),
  ):
    with pytest.raises(ValueError, match=message):
      tars3d_mjx.make_env("transform", overrides)


def _fastest_fold_s(direction: str) -> float:
  """The servo's no-load speed over a fold's travel: 0 to 72 deg to roll, 90 down to 54 deg to walk."""
  share = {"walk->roll": modes.ROLL_FOLD, "roll->walk": 1 - modes.WALK_FOLD}[direction]
  return share * (math.pi / 2) / c.SERVO_NO_LOAD_SPEED_RAD_S


def _fold_policy(obs):
  """A scripted fold: outer hips to 90 deg on a roll command, to 0 on a walk command."""
  roll = obs[..., COMMAND.start] > 0
  action = jnp.zeros(obs.shape[:-1] + (7,))
  outer = jnp.where(roll, FOLD_ACTION, 0.0)[..., None]
  return action.at[..., jnp.array([0, 2])].set(outer)


@pytest.fixture(scope="module")
def scripted_fold():
  """4 envs of the transform env on the schedule walk 0.5 s, roll 1 s, walk 1 s under the scripted
  fold, stepped under jit(vmap) through `rollout`, with what each step logs."""
  env = tars3d_mjx.make_env("transform", {"command.schedule": "walk:0.5,roll:1,walk:1"})
  hips = env.qpos_index[:3]

  def record(s):
    return {
      "mode": s.info["mode"],
      "command_obs": s.obs[:, COMMAND],
      "performed": modes.performed(jnp, s.pipeline_state.qpos[:, hips]),
      "hips": s.pipeline_state.qpos[:, hips],
      "done": s.done,
      "mode_reward": s.metrics["reward/mode"],
      "wrong_mode_cost": s.metrics["reward/wrong_mode"],
      "transition_reward": s.metrics["reward/transition"],
      "spin_reward": s.metrics["reward/spin"],
      "fold_reward": s.metrics["reward/fold"],
      "progress_reward": s.metrics["reward/progress"],
      "reward": s.reward,
    }

  def run(rng):
    state = jax.vmap(env.reset)(jax.random.split(rng, 4))
    return state.obs, rollout(env, _fold_policy, state, 250, record)[1]

  obs0, out = jax.jit(run)(jax.random.PRNGKey(0))
  return env, np.asarray(obs0), jax.tree_util.tree_map(np.asarray, out)


@pytest.mark.xdist_group("scripted_fold")  # one worker builds the module fixture once
def test_the_env_under_jit_vmap_follows_its_schedule(scripted_fold):
  env, obs0, out = scripted_fold
  assert obs0.shape == (4, obs_lib.OBS_SIZE + modes.COMMAND_SIZE) == (4, env.policy_observation_size)
  assert env.observation_layout[-2:] == modes.COMMAND_LAYOUT
  assert np.all(obs0[:, COMMAND] == [-1.0, 0.25])  # starts commanded to walk at 0.25 m/s
  mode = out["mode"][:, 0]
  # Step k of the rollout is the (k+1)-th: walk for steps 0-49, roll for 50-149, then walk.
  assert np.all(mode[:50] == 0) and np.all(mode[50:150] == 1) and np.all(mode[150:] == 0)
  assert np.all(out["mode"] == out["mode"][:, :1])
  want_obs = np.where(mode[:, None] == 1, [1.0, 0.5], [-1.0, 0.25])
  assert np.allclose(out["command_obs"][:, 0], want_obs)
  assert np.all(np.isfinite(out["reward"]))


@pytest.mark.xdist_group("scripted_fold")  # one worker builds the module fixture once
def test_the_scripted_fold_is_labelled_and_rewarded_as_it_goes(scripted_fold):
  env, _, out = scripted_fold
  performed, done = out["performed"], out["done"]
  alive = np.cumprod(1 - done, axis=0) > 0
  # The script folds and unfolds without balancing: some starts tip over end on end as they unfold.
  assert alive[-1].sum() >= 2, "the scripted fold falls from most starts"
  assert np.all(performed[:50] == modes.WALK)
  # The fold, at the hip servo's speed (about 1.57 rad at 6.1 rad/s: ~0.3 s), then rolling pose.
  assert np.all(performed[120:150] == modes.ROLL)
  assert np.all(performed[230:, alive[-1]] == modes.WALK)
  metrics = evaluate.transform_metrics_from_arrays(
    (out["mode"], performed, done, np.zeros_like(out["reward"])), env.dt, settle_steps=10
  )
  assert metrics["fall_rate"] == pytest.approx(1 - alive[-1].mean())
  rows = metrics["transitions"]
  assert rows["walk->roll"]["success_rate"] == 1.0 and rows["roll->walk"]["success_rate"] == 1.0
  for direction in ("walk->roll", "roll->walk"):
    assert _fastest_fold_s(direction) < rows[direction]["median_time_s"] < 0.7, (direction, rows[direction])
  # mode: paid in the commanded mode's pose, not mid-fold; transition: once per env per change.
  scale = env.config.reward.scales
  match = performed == out["mode"]
  assert np.allclose(out["mode_reward"], np.where(match, scale.mode, 0.0))
  # wrong_mode: a cost from the change until the pose leaves the old mode (standing at step 50).
  other = (performed != out["mode"]) & (performed != modes.BETWEEN)
  assert other[50].all() and np.allclose(out["wrong_mode_cost"], np.where(other, scale.wrong_mode, 0.0))
  assert np.allclose(out["transition_reward"][50:150].sum(0), scale.transition)
  assert np.allclose(out["transition_reward"][150:].sum(0), scale.transition)
  assert np.all(out["transition_reward"][:50] == 0)  # the first mode counts as reached
  assert np.all(out["spin_reward"][:50] == 0) and np.all(out["spin_reward"][170:] == 0)  # spin: roll only
  # fold: full in the commanded mode's pose, partial while folding toward it; progress: none
  # outside the commanded mode's pose (command.progress_in_mode).
  live = alive & ~done.astype(bool)
  assert np.allclose(out["fold_reward"][match & live], scale.fold)
  folding = (performed == modes.BETWEEN) & live
  assert folding.any() and np.all((out["fold_reward"][folding] > 0) & (out["fold_reward"][folding] < scale.fold))
  assert np.all(out["progress_reward"][~match] == 0)
  assert np.any(out["progress_reward"][match & live] != 0)


def _commanded_policy_file(tmp_path, fold=True):
  """A valid commanded policy file: the shipped CPU roll policy's shape with two command inputs,
  and weights that fold the outer hips on a roll command and unfold them on walk (`fold`)."""
  data = dict(np.load(REPO / "policies" / "roll_cpu.npz"))
  n = int(data["layer_count"])
  for i in range(n):
    data.pop(f"layer_{i}_kernel"), data.pop(f"layer_{i}_bias")
  size = obs_lib.OBS_SIZE + modes.COMMAND_SIZE
  k0 = np.zeros((size, 4), np.float32)
  k0[COMMAND.start, 0] = 1.0  # hidden 0 = elu(command_roll): 1 on roll, -0.632 on walk
  k1 = np.zeros((4, 14), np.float32)
  gain = math.atanh(FOLD_ACTION) / (1 - math.expm1(-1.0))  # tanh(gain (h + 0.632)): FOLD_ACTION, 0
  if fold:
    k1[0, [0, 2]] = gain
  b1 = np.zeros(14, np.float32)
  b1[[0, 2]] = -gain * math.expm1(-1.0) if fold else 0.0
  b1[7:] = -3.0  # the scale half
  data.update(
    layer_count=np.array(2),
    layer_0_kernel=k0,
    layer_0_bias=np.zeros(4, np.float32),
    layer_1_kernel=k1,
    layer_1_bias=b1,
    obs_size=np.array(size),
    obs_mean=np.zeros(size, np.float32),
    obs_std=np.ones(size, np.float32),
    obs_layout_names=np.array([n for n, _ in obs_lib.OBS_LAYOUT + modes.COMMAND_LAYOUT]),
    obs_layout_sizes=np.array([s for _, s in obs_lib.OBS_LAYOUT + modes.COMMAND_LAYOUT]),
    command_speeds_m_s=np.array([0.25, 0.5]),
    locked_mask=np.zeros(7, bool),
    locked_value=np.zeros(7),
    up_kind=np.array("legs"),
  )
  path = tmp_path / "transform.npz"
  np.savez(path, **data)
  return path


def test_a_commanded_policy_follows_a_mode_schedule_through_the_runtime(tmp_path):
  from tars3d_mjx.runtime import Policy, loop
  from tars3d_mjx.runtime.sim import SimBackend

  policy = Policy.load(_commanded_policy_file(tmp_path))
  assert policy.spec.takes_command
  schedule = modes.parse_schedule("walk:0.5,roll:1,walk:1")
  log = tmp_path / "run.jsonl"
  summary = loop.run(policy.action, SimBackend(), policy.spec, 2.5, mode_schedule=schedule, log_path=log)
  transitions = summary["transitions"]
  assert [t["direction"] for t in transitions] == ["walk->roll", "roll->walk"]
  assert all(_fastest_fold_s(t["direction"]) < t["time_s"] < 0.7 for t in transitions), transitions
  assert set(summary["speed_by_mode_m_s"]) == {"walk", "roll"}
  rows = [r for r in map(__import__("json").loads, log.read_text().splitlines()) if "obs" in r]
  commands = np.array([r["obs"][COMMAND.start] for r in rows])
  assert np.all(commands[:50] == -1) and np.all(commands[50:150] == 1) and np.all(commands[150:] == -1)
  # The fold goes at the servos' rate limit: no period moves an outer hip more than one step.
  targets = np.array([r["targets"] for r in rows])
  assert np.all(np.abs(np.diff(targets[:, [0, 2]], axis=0)) <= policy.spec.max_step[[0, 2]] + 1e-9)
  with pytest.raises(ValueError, match="takes a mode command: give a mode schedule"):
    loop.run(policy.action, SimBackend(), policy.spec, 0.1)


def test_tars3d_run_mode_schedule_errors_are_one_line(tmp_path):
  from tars3d_mjx import cli

  commanded = _commanded_policy_file(tmp_path)
  with pytest.raises(SystemExit, match=r"^tars3d run: --mode-schedule: .*unknown mode 'jump'"):
    cli.main(["run", "--policy", str(commanded), "--mode-schedule", "walk:1,jump:1"])
  single = REPO / "policies" / "roll_cpu.npz"
  with pytest.raises(SystemExit, match=r"roll_cpu.npz takes no mode command"):
    cli.main(["run", "--policy", str(single), "--mode-schedule", "walk:1"])


def test_a_commanded_policy_file_must_carry_the_command_layout(tmp_path):
  from tars3d_mjx.runtime import Policy, PolicyFileError

  path = _commanded_policy_file(tmp_path)
  data = dict(np.load(path))
  data["obs_layout_names"] = np.array([n for n, _ in obs_lib.OBS_LAYOUT] + ["x", "y"])
  np.savez(tmp_path / "bad.npz", **data)
  with pytest.raises(PolicyFileError, match="observation layout"):
    Policy.load(tmp_path / "bad.npz")
  data = dict(np.load(path), command_speeds_m_s=np.array([0.25, np.nan]))
  np.savez(tmp_path / "nan.npz", **data)
  with pytest.raises(PolicyFileError, match=r"command_speeds_m_s \[0.25, nan\]"):
    Policy.load(tmp_path / "nan.npz")


def test_init_from_a_single_task_run_adds_the_command_inputs_with_zero_weights(tiny_roll_run):
  """--init-from of a walk or roll run into transform: the networks take the two command inputs
  with zero weights, so the new run starts as the source's policy, whatever the command."""
  import ml_collections

  from tars3d_mjx import rundir, training
  from tars3d_mjx.compat import import_mjx
  from tars3d_mjx.ppo_config import make_network_factory, ppo_config

  import_mjx()
  from brax.training.acme import running_statistics
  from brax.training.agents.ppo import networks as ppo_networks

  env = tars3d_mjx.make_env("transform")
  cfg = ppo_config("transform", "tiny")
  tree, record = training.init_from_source(tiny_roll_run, env, cfg)
  assert record["command_inputs_added"] == modes.COMMAND_SIZE
  _, source = rundir.load_checkpoint_tree(tiny_roll_run)

  def policy_fn(state_dict, obs_size):
    network = make_network_factory(ml_collections.ConfigDict(cfg))(
      obs_size, env.action_size, preprocess_observations_fn=running_statistics.normalize
    )
    normalizer, policy, value = rundir.inference_params(state_dict)
    fn = ppo_networks.make_inference_fn(network)((rundir.policy_normalizer(normalizer), policy, value), True)
    return lambda obs: np.asarray(fn(obs, jax.random.PRNGKey(0))[0])

  obs = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (5, obs_lib.OBS_SIZE)))
  command = np.array([[1.0, 0.5], [-1.0, 0.25], [1.0, 3.0], [-1.0, 0.0], [1.0, -2.0]])
  widened = policy_fn(tree, env.policy_observation_size)(np.concatenate([obs, command], axis=-1))
  # To float32 rounding: the wider first layer sums its products in another order.
  np.testing.assert_allclose(widened, policy_fn(source, obs_lib.OBS_SIZE)(obs), atol=2e-5)
  first = sorted(tree["params"]["value"]["params"])[0]
  assert tree["params"]["value"]["params"][first]["kernel"].shape[0] == env.policy_observation_size


def test_the_gait_classifier_labels_each_moment_with_its_mode():
  from tars3d_mjx import gaits

  t = np.arange(300) * 0.01
  fold = np.clip((t - 1.0) / 0.3, 0, 1) * (math.pi / 2)  # folds from 1.0 s to 1.3 s
  hips = np.stack([fold, np.zeros_like(t), -fold], axis=1)
  traj = gaits.Trajectory(
    dt=0.01,
    centre=np.zeros((300, 3)),
    yaw=np.zeros(300),
    pitch=np.zeros(300),
    hips=hips,
    contacts=np.ones((300, 4), bool),
    fallen=np.zeros(300, bool),
  )
  labels = gaits.performed_modes(traj)
  assert np.all(labels[130:] == modes.ROLL)
  assert np.all(labels[:118] == modes.WALK)  # the less folded hip below 54 deg: fold < 0.6 of 90 deg
  assert set(labels[119:124].tolist()) == {modes.BETWEEN}
  commanded = (t >= 0.9).astype(int)
  (switch,) = modes.transitions(commanded, labels, 0.01)
  assert switch["direction"] == "walk->roll" and switch["time_s"] == pytest.approx(0.1 + 0.3 * 0.8, abs=0.011)


def test_a_transform_policy_exports_with_its_command_and_runs_in_numpy(tmp_path):
  """Trained randomized (the full config), with the privileged critic: the policy file holds the
  command layout and speeds, and the numpy policy matches Flax on commanded observations."""
  from brax.training.agents.ppo import networks as ppo_networks

  from tars3d_mjx import export, ppo_config
  from tars3d_mjx.runtime import Policy

  env = tars3d_mjx.make_env("transform", {"randomize.enabled": True})
  size = obs_lib.OBS_SIZE + modes.COMMAND_SIZE
  assert env.observation_size["state"] == (size,) and env.policy_observation_size == size
  cfg = ppo_config.ppo_config("transform", "tiny")
  network, params, key, rng = privileged_policy(env, cfg)
  path = tmp_path / "transform.npz"
  np.savez(path, **export.export_arrays(env, params, checksum="test"))
  policy = Policy.load(path)
  assert policy.spec.takes_command and policy.spec.command_speeds_m_s.tolist() == [0.25, 0.5]
  assert not np.any(policy.spec.locked_mask)
  obs = rng.normal(1.0, 2.0, (16, size)).astype(np.float32)
  theirs = ppo_networks.make_inference_fn(network)(params, deterministic=True)({"state": obs}, key)[0]
  np.testing.assert_allclose(policy.action(obs), np.asarray(theirs), atol=1e-5)


def test_init_from_a_policy_file_starts_as_that_policy_beside_a_fresh_critic(tmp_path):
  """--init-from policies/walk.npz into a randomized transform run (privileged critic): the new
  run's state starts as the file's policy and normaliser (the command inputs with zero weights)
  and keeps its fresh value function; the privileged statistics begin with the file's. A file
  whose action mapping or network differs is refused, naming what differs."""
  import flax.serialization

  from tars3d_mjx import rundir, training
  from tars3d_mjx.compat import import_mjx
  from tars3d_mjx.ppo_config import make_network_factory, ppo_config
  from tars3d_mjx.runtime.policy import Policy

  import_mjx()
  from brax.training.acme import running_statistics, specs
  from brax.training.agents.ppo import networks as ppo_networks
  import ml_collections

  source = REPO / "policies" / "walk.npz"
  env = tars3d_mjx.make_env("transform", overrides={"randomize.enabled": True})
  assert env.privileged_critic
  cfg = ppo_config("transform", "tiny")
  tree, record = training.init_from_policy_file(source, env, cfg)
  assert record["policy"] == str(source) and record["command_inputs_added"] == modes.COMMAND_SIZE
  assert tuple(cfg.policy_layers) == (400, 200, 100) and tuple(cfg.value_layers) == (32, 32)

  # The fresh state dict of the new run, as Brax builds it.
  sizes = env.observation_size
  network = make_network_factory(ml_collections.ConfigDict(cfg), privileged_critic=True)(
    sizes, env.action_size, preprocess_observations_fn=running_statistics.normalize
  )
  k1, k2 = jax.random.split(jax.random.PRNGKey(0))
  stats = running_statistics.init_state({k: specs.Array(s, jnp.float32) for k, s in sizes.items()})
  template = {
    "params": {"policy": network.policy_network.init(k1), "value": network.value_network.init(k2)},
    "normalizer_params": flax.serialization.to_state_dict(stats),
    "env_steps": np.zeros(()),
  }
  template = jax.tree_util.tree_map(np.asarray, template)
  full = training.complete_init_tree(template, tree)
  assert full["params"]["value"] is template["params"]["value"]
  norm = full["normalizer_params"]
  count = (int(norm["count"]["hi"]) << 32) + int(norm["count"]["lo"])
  assert count == training.POLICY_FILE_SAMPLES
  loaded = Policy.load(source)
  n = obs_lib.OBS_SIZE
  priv = norm["mean"]["privileged_state"]
  assert priv.shape == (sizes["privileged_state"][0],)
  np.testing.assert_array_equal(priv[:n], loaded.obs_mean)
  np.testing.assert_array_equal(priv[n:], 0.0)
  np.testing.assert_array_equal(norm["std"]["privileged_state"][n:], 1.0)
  np.testing.assert_allclose(norm["summed_variance"]["privileged_state"][n:], count)

  normalizer, policy, value = rundir.inference_params(full)
  fn = ppo_networks.make_inference_fn(network)((normalizer, policy, value), True)
  obs = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (4, n))) * loaded.obs_std + loaded.obs_mean
  command = np.array([[1.0, 0.5], [-1.0, 0.25], [1.0, 3.0], [-1.0, 0.0]])
  actions = np.asarray(fn({"state": np.concatenate([obs, command], -1)}, jax.random.PRNGKey(0))[0])
  np.testing.assert_allclose(actions, loaded.action(obs), atol=2e-5)

  data = dict(np.load(source))
  np.savez(tmp_path / "slow.npz", **dict(data, max_step=data["max_step"] * 0.5))
  with pytest.raises(ValueError, match=r"slow.npz: its action mapping's max_step \[.*\] differs from the env's"):
    training.init_from_policy_file(tmp_path / "slow.npz", env, ppo_config("transform", "tiny"))
  with pytest.raises(ValueError, match=r"policy_layers=\(64, 64\) differs from the policy file's \(400, 200, 100\)"):
    training.init_from_policy_file(source, env, ppo_config("transform", "tiny"), {"policy_layers": (64, 64)})
  transform_file = tmp_path / "transform.npz"
  commanded = dict(
    data,
    obs_layout_names=np.array(list(data["obs_layout_names"]) + [n for n, _ in modes.COMMAND_LAYOUT]),
    obs_layout_sizes=np.array(list(data["obs_layout_sizes"]) + [s for _, s in modes.COMMAND_LAYOUT]),
    obs_size=np.array(n + modes.COMMAND_SIZE),
    obs_mean=np.concatenate([data["obs_mean"], np.zeros(2, np.float32)]),
    obs_std=np.concatenate([data["obs_std"], np.ones(2, np.float32)]),
    layer_0_kernel=np.concatenate([data["layer_0_kernel"], np.zeros((2, 400), np.float32)]),
    command_speeds_m_s=np.array([0.25, 0.5]),
  )
  np.savez(transform_file, **commanded)
  with pytest.raises(ValueError, match=r"transform.npz: its policy observes .*command_roll.*, the walk env"):
    training.init_from_policy_file(transform_file, tars3d_mjx.make_env("walk"), ppo_config("walk", "tiny"))


def test_transform_runs_saved_before_the_wrong_mode_cost_keep_their_reward():
  from tars3d_mjx import rundir

  cfg = tars3d_mjx.default_config("transform").to_dict()
  assert cfg["reward"]["scales"].pop("wrong_mode") < 0  # a run saved before the term existed
  env = rundir.env_from_run({"task": "transform", "env_config": cfg})
  assert env.config.reward.scales.wrong_mode == 0.0
  roll = rundir.env_from_run({"task": "roll", "env_config": tars3d_mjx.default_config("roll").to_dict()})
  assert "wrong_mode" not in roll.config.reward.scales


def test_the_schedule_through_the_runtime_from_several_starts():
  import json
  import sys

  root = pathlib.Path(__file__).resolve().parents[1]
  sys.path.insert(0, str(root / "benchmarks"))
  import transform_runtime

  config = json.loads((root / "benchmarks" / "results" / "transform_h100_config.json").read_text())
  r = transform_runtime.measure(root / "policies" / "transform.npz", config, starts=2, progress=False)
  # Each start follows walk -> roll -> walk -> roll: three commanded changes, each timed or None.
  assert [len(run["transitions"]) for run in r["runs"]] == [3, 3]
  assert r["transitions"]["walk->roll"]["count"] == 4 and r["transitions"]["roll->walk"]["count"] == 2
  assert set(r["speed_by_mode_m_s"]) == {"walk", "roll"} and 0.0 <= r["fall_rate"] <= 1.0
  assert r["physics"] == {k: config["env_config"]["physics"][k] for k in r["physics"]}
  assert list(r["falls_by_phase"]) == ["walk 0-5 s", "roll 5-10 s", "walk 10-15 s", "roll 15-20 s"]
  assert sum(r["falls_by_phase"].values()) == pytest.approx(1.0 if r["fall_rate"] else 0.0)
  # Two starts are two draws of the reset noise.
  assert r["runs"][0]["speed"] != r["runs"][1]["speed"]
  with pytest.raises(SystemExit, match="takes no mode command"):
    transform_runtime.measure(root / "policies" / "roll.npz", config, starts=1, progress=False)


def test_unfold_falls_splits_the_walk_phase_falls_by_speed_and_spoke_angle():
  """benchmarks/transform_falls.py on hand-made arrays: 8 episodes, the command at step 4, the walk
  phase to step 8; one episode down before the command, two fall in the walk, one after it (not counted)."""
  import sys

  sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
  import transform_falls as tf

  steps, episodes = 10, 8
  done = np.zeros((steps, episodes))
  done[2, 0] = 1  # down before the command: not counted
  done[5, 1] = done[6, 2] = 1  # fall in the walk phase
  done[9, 3] = 1  # after it
  speed = np.tile(np.array([0.0, 0.1, 0.2, 0.3, 0.5, 0.6, 0.7, 0.8]), (steps, 1))
  spoke = math.radians(45)
  pitch = np.tile(np.array([0.0, 0.1, 0.1, 0.3, 0.55, 0.8, 0.8, 0.8]) * spoke + 3 * spoke, (steps, 1))
  r = tf.unfold_falls(speed, pitch, done, command_step=4, end_step=8)
  assert (r["episodes"], r["up_at_command"], r["fell_in_walk"], r["fell_by_walk_end"]) == (8, 7, 2, 3)
  assert [b["episodes"] for b in r["by_speed"]] == [2, 1, 2, 2]  # quartile edges 0.1, 0.25, 0.5, 0.65, 0.8
  assert [b["fell"] for b in r["by_speed"]] == [2, 0, 0, 0]  # both falls are the slowest two
  assert [b["episodes"] for b in r["by_spoke"]] == [2, 1, 1, 3]  # 0.1, 0.1 | 0.3 | 0.55 | 0.8 x3 of a spoke
  assert [b["fell"] for b in r["by_spoke"]] == [2, 0, 0, 0]
