"""Exporter parity (numpy vs Flax), policy-file validation, and the safety layer's guarantees."""

from conftest import compiled, privileged_policy
from hypothesis import given, settings
from hypothesis import strategies as st
import jax
import numpy as np
import pytest

from tars3d_mjx import constants as c
from tars3d_mjx import export, ppo_config
from tars3d_mjx.runtime import Policy, PolicyFileError
from tars3d_mjx.runtime.safety import safe_targets


@pytest.fixture(scope="module")
def random_policy(tmp_path_factory):
  """A randomly initialised [400, 200, 100] ELU policy with a non-trivial normaliser."""
  from brax.training.acme import running_statistics
  from brax.training.agents.ppo import networks as ppo_networks

  env, _, _ = compiled("roll")
  cfg = ppo_config.ppo_config("roll", "full")
  network = ppo_config.make_network_factory(cfg)(
    env.observation_size, env.action_size, preprocess_observations_fn=running_statistics.normalize
  )
  key = jax.random.PRNGKey(3)
  policy_params = network.policy_network.init(key)
  stats = running_statistics.init_state(jax.ShapeDtypeStruct((env.observation_size,), np.float32))
  rng = np.random.default_rng(0)
  stats = running_statistics.update(stats, rng.normal(2.0, 3.0, (256, env.observation_size)).astype(np.float32))
  params = (stats, policy_params, None)
  path = tmp_path_factory.mktemp("export") / "policy.npz"
  arrays = export.export_arrays(env, params, checksum="test")
  np.savez(path, **arrays)
  make = ppo_networks.make_inference_fn(network)
  flax_fn = jax.jit(lambda obs: make(params, deterministic=True)(obs, key)[0])
  return path, flax_fn, env


def test_numpy_policy_matches_flax(random_policy):
  path, flax_fn, env = random_policy
  policy = Policy.load(path)
  obs = np.random.default_rng(1).normal(2.0, 3.0, (1000, env.observation_size)).astype(np.float32)
  ours = policy.action(obs)
  theirs = np.asarray(flax_fn(obs))
  assert np.max(np.abs(ours - theirs)) <= 1e-5
  assert np.abs(ours).max() > 0.1  # a real, non-constant output


def test_bad_policy_files_are_named(random_policy, tmp_path):
  path, _, _ = random_policy
  data = dict(np.load(path))
  old = tmp_path / "old.npz"
  np.savez(old, **{**data, "schema_version": np.array(0)})
  with pytest.raises(PolicyFileError, match="schema version 0"):
    Policy.load(old)
  partial = tmp_path / "partial.npz"
  np.savez(partial, **{k: v for k, v in data.items() if k != "obs_std"})
  with pytest.raises(PolicyFileError, match="missing entries.*obs_std"):
    Policy.load(partial)
  junk = tmp_path / "junk.npz"
  junk.write_bytes(b"not a zip")
  with pytest.raises(PolicyFileError, match="not a readable"):
    Policy.load(junk)
  pickled = tmp_path / "pickled.npz"
  np.savez(pickled, **{**data, "activation": np.array([{"code": 1}], dtype=object)})
  with pytest.raises(PolicyFileError):
    Policy.load(pickled)  # object arrays need pickle: refused


LOW = np.array([-c.HIP_RANGE_RAD] * 3 + [c.SLIDE_RANGE_M[0]] * 4)
HIGH = np.array([c.HIP_RANGE_RAD] * 3 + [c.SLIDE_RANGE_M[1]] * 4)
STEP = np.array([c.SERVO_NO_LOAD_SPEED_RAD_S * c.CONTROL_DT_S] * 3 + [c.SHANK_SPEED_M_S * c.CONTROL_DT_S] * 4)
anything = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=300, deadline=None)
@given(desired=st.lists(anything, min_size=7, max_size=7), last=st.lists(st.floats(-10, 10), min_size=7, max_size=7))
def test_safety_never_leaves_limits(desired, last):
  last_safe = np.clip(np.array(last), LOW, HIGH)
  out, held = safe_targets(np.array(desired), last_safe, LOW, HIGH, STEP)
  assert np.all(np.isfinite(out))
  assert np.all(out >= LOW) and np.all(out <= HIGH)
  assert np.all(np.abs(out - last_safe) <= STEP + 1e-12)
  if not np.all(np.isfinite(desired)):
    assert held and np.array_equal(out, last_safe)


def test_runtime_policy_needs_no_jax(random_policy):
  import subprocess
  import sys

  path, _, env = random_policy
  code = (
    "import sys, numpy as np; from tars3d_mjx.runtime import Policy; "
    f"p = Policy.load({str(path)!r}); a = p.action(np.zeros({env.observation_size})); "
    "assert a.shape == (7,) and 'jax' not in sys.modules, sorted(m for m in sys.modules if 'jax' in m)"
  )
  subprocess.run([sys.executable, "-c", code], check=True, cwd=str(c.PACKAGE_ROOT.parent))


def test_cli_run_sim_backend(random_policy, tmp_path, capsys):
  import json

  from tars3d_mjx import cli

  path, _, _ = random_policy
  log = tmp_path / "run.jsonl"
  assert cli.main(["run", "--policy", str(path), "--backend", "sim", "--duration", "0.5", "--log", str(log)]) == 0
  lines = log.read_text().splitlines()
  assert len(lines) == 51 and json.loads(lines[-1])["summary"]["steps"] == 50
  first = json.loads(lines[0])
  assert len(first["obs"]) == 35 and len(first["targets"]) == 7
  t = np.array([json.loads(line)["targets"] for line in lines[:-1]])
  assert np.all(t >= LOW - 1e-12) and np.all(t <= HIGH + 1e-12)
  assert np.all(np.abs(np.diff(t, axis=0)) <= STEP + 1e-9)
  with pytest.raises(ConnectionError, match="cannot open /dev/nonexistent"):
    cli.main(["run", "--policy", str(path), "--backend", "dynamixel", "--port", "/dev/nonexistent"])


def test_an_asymmetric_actor_critic_exports_the_policy_and_its_inputs_only(tmp_path):
  """Trained with a privileged critic, the checkpoint's normaliser holds {"state",
  "privileged_state"}: the policy file keeps the policy's statistics and layers, nothing of the value."""
  from brax.training.agents.ppo import networks as ppo_networks

  import tars3d_mjx
  from tars3d_mjx import randomize

  env = tars3d_mjx.make_env("roll", overrides={"randomize.enabled": True})
  assert env.privileged_critic
  cfg = ppo_config.ppo_config("roll", "tiny")
  network, params, key, rng = privileged_policy(env, cfg)
  path = tmp_path / "policy.npz"
  np.savez(path, **export.export_arrays(env, params, checksum="test"))
  data = dict(np.load(path))
  assert data["obs_size"] == env.policy_observation_size and data["obs_mean"].shape == (env.policy_observation_size,)
  assert not any(k.startswith("value") for k in data)
  assert data["layer_count"] == len(cfg.policy_layers) + 1
  policy = Policy.load(path)
  make = ppo_networks.make_inference_fn(network)
  obs = rng.normal(1.0, 2.0, (16, env.policy_observation_size)).astype(np.float32)
  privileged = rng.normal(size=(16, env.policy_observation_size + randomize.PRIVILEGED_SIZE)).astype(np.float32)
  theirs = make(params, deterministic=True)({"state": obs, "privileged_state": privileged}, key)[0]
  np.testing.assert_allclose(policy.action(obs), np.asarray(theirs), atol=1e-5)
