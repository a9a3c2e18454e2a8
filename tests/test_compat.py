"""The compatibility layer: the jax shim, and JAX's persistent compilation cache."""

import functools
import os
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest

from tars3d_mjx import compat

REPO = pathlib.Path(__file__).resolve().parents[1]


def test_compat_shim_on_installed_jax(monkeypatch):
  if compat.has_native_device_put_replicated():
    native = jax.device_put_replicated
    assert compat.install() is False and jax.device_put_replicated is native
  else:
    assert compat.install() is True
  x = jax.device_put_replicated({"w": jax.numpy.arange(3.0)}, jax.local_devices())
  assert x["w"].shape == (jax.local_device_count(), 3)
  assert jax.pmap(lambda w: w * 2)(x["w"]).tolist()[0] == [0.0, 2.0, 4.0]
  # Where jax has the function, the shim leaves it alone.
  sentinel = lambda v, d: "native"
  monkeypatch.setattr(jax, "device_put_replicated", sentinel, raising=False)
  assert compat.install() is False and jax.device_put_replicated is sentinel


def test_the_cache_holds_the_training_epoch_and_the_evaluation(tiny_roll_run):
  """The session's tiny run wrote its programs to the cache, the epoch among them: it carries no
  host callback (whose pointer would make its cache key differ in every process). The cache is
  the whole session's (other tests jit env resets into it): that the evaluator compiles no reset
  of its own is `test_the_evaluator_compiles_no_reset_and_its_unroll_once`'s to show."""
  names = {p.name.split("-")[0] for p in pathlib.Path(os.environ[compat.CACHE_ENV]).iterdir()}
  assert {"jit__fun", "jit_generate_eval_unroll"} <= names, names


def test_the_cache_is_on_by_default_and_off_with_one_flag(tmp_path, tiny_roll_run):
  code = (
    "import jax, sys; from tars3d_mjx import training; "
    "training.train('roll', sys.argv[1], resume=True, progress=False, compile_cache=eval(sys.argv[2])); "
    "print(jax.config.jax_compilation_cache_dir)"
  )
  env = dict(os.environ, PYTHONPATH=str(REPO))
  env.pop(compat.CACHE_ENV)

  def cache_dir(flag, **extra):
    out = subprocess.run(
      [sys.executable, "-c", code, str(tiny_roll_run), flag], env=dict(env, **extra), capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip().splitlines()[-1]

  assert cache_dir("True", XDG_CACHE_HOME=str(tmp_path)) == str(tmp_path / "tars3d" / "jax")
  assert cache_dir("True", **{compat.CACHE_ENV: str(tmp_path / "mine")}) == str(tmp_path / "mine")
  assert cache_dir("True", **{compat.CACHE_ENV: "off"}) == "None"
  assert cache_dir("False") == "None"  # tars3d train --no-compile-cache


def test_live_training_metrics_compile_nothing_per_finished_episode_count():
  """Brax's live training metrics select finished episodes by a boolean mask; under the training
  hooks a new count of finished episodes compiles no program (on jax arrays, each compiled ~10)."""
  from brax.training import logger

  from tars3d_mjx import timing

  compiles = [0]
  jax.monitoring.register_event_duration_secs_listener(
    lambda event, duration, **kw: compiles.__setitem__(0, compiles[0] + (event == timing.COMPILE_EVENT))
  )
  jnp = jax.numpy
  aggregator = logger.EpisodeMetricsLogger(steps_between_logging=1e9)
  counts = []
  with compat.training_metrics_on_host():
    for ended in (1, 2, 3, 5):
      dones = jnp.zeros((6, 8)).at[0, :ended].set(1.0)
      episode = {"length": jnp.full((6, 8), 4.0), "forward_speed": jnp.ones((6, 8))}
      before = compiles[0]
      aggregator.update_episode_metrics(episode, dones, {"loss": jnp.ones((3, 2))})
      counts.append(compiles[0] - before)
  assert counts[1:] == [0, 0, 0], counts
  assert len(aggregator._ep_metrics_buffer["forward_speed"]) == 1 + 2 + 3 + 5


def test_replicating_and_unreplicating_a_state_compiles_nothing():
  """`compat.device_put_replicated` (a resumed or --init-from state) and the training tap's
  `unreplicated` copy every leaf without an XLA program: on a GPU each would be a compilation
  of its own per leaf shape."""
  from tars3d_mjx import timing, training

  compiles = [0]
  jax.monitoring.register_event_duration_secs_listener(
    lambda event, duration, **kw: compiles.__setitem__(0, compiles[0] + (event == timing.COMPILE_EVENT))
  )
  tree = {"w": np.arange(6.0).reshape(2, 3), "n": 7, "s": 0.5, "hi": np.zeros((), np.uint32), "k": np.ones(17, np.int8)}
  replicated = compat.device_put_replicated(tree, jax.local_devices())
  tap = training._StateTap(None, jax.local_device_count())
  tap.latest = replicated
  back = tap.unreplicated()
  assert compiles[0] == 0
  assert {k: (v.dtype, v.shape) for k, v in replicated.items()} == {
    "w": (np.float32, (jax.local_device_count(), 2, 3)),
    "n": (np.int32, (jax.local_device_count(),)),
    "s": (np.float32, (jax.local_device_count(),)),
    "hi": (np.uint32, (jax.local_device_count(),)),
    "k": (np.int8, (jax.local_device_count(), 17)),
  }
  assert not any(jax.typeof(v).weak_type for v in replicated.values())
  np.testing.assert_array_equal(back["w"], tree["w"])
  assert back["n"] == 7 and back["s"] == 0.5


def _xla_flags_after(monkeypatch, hook, opt_out_env, version, flags=None, opt_out=None):
  """XLA_FLAGS after one of the package's flag hooks runs with this jaxlib version, XLA_FLAGS and opt-out."""
  from importlib import metadata

  monkeypatch.setattr(metadata, "version", lambda name: version)
  for name, value in (("XLA_FLAGS", flags), (opt_out_env, opt_out)):
    if value is None:
      monkeypatch.delenv(name, raising=False)
    else:
      monkeypatch.setenv(name, value)
  hook()
  return os.environ.get("XLA_FLAGS")


def test_fast_cpu_compile_sets_its_flag_only_where_jaxlib_has_it(monkeypatch):
  import tars3d_mjx

  run = functools.partial(_xla_flags_after, monkeypatch, tars3d_mjx._fast_cpu_compile, tars3d_mjx.FAST_CPU_COMPILE_ENV)

  assert run("0.10.2") == "--xla_cpu_use_fusion_emitters=false"
  assert run("0.10.2", flags="--xla_force_host_platform_device_count=2") == (
    "--xla_force_host_platform_device_count=2 --xla_cpu_use_fusion_emitters=false"
  )
  assert run("0.10.2", flags="--xla_cpu_use_fusion_emitters=true") == "--xla_cpu_use_fusion_emitters=true"
  assert run("0.10.2", opt_out="0") is None
  assert run("0.11.2") is None and run("0.9.0") is None  # XLA aborts on a flag it does not know
  assert run("unknown") is None


def test_fast_gpu_compile_turns_triton_gemm_off_unless_told_otherwise(monkeypatch):
  import tars3d_mjx

  run = functools.partial(_xla_flags_after, monkeypatch, tars3d_mjx._fast_gpu_compile, tars3d_mjx.FAST_GPU_COMPILE_ENV)

  assert run("0.11.2") == run("0.10.2") == "--xla_gpu_enable_triton_gemm=false"
  assert run("0.11.2", flags="--xla_gpu_autotune_level=0") == (
    "--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false"
  )
  assert run("0.11.2", flags="--xla_gpu_enable_triton_gemm=true") == "--xla_gpu_enable_triton_gemm=true"
  assert run("0.11.2", opt_out="off") is None
  assert run("0.9.0") is None and run("unknown") is None  # XLA aborts on a flag it does not know


def test_the_package_sets_its_xla_flags_before_jax_starts_and_xla_accepts_them():
  """A fresh interpreter: importing tars3d_mjx puts its flags in XLA_FLAGS, and this jaxlib's XLA
  starts with them (it aborts the process on a flag it does not know)."""
  import subprocess
  import sys

  env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "TARS3D_FAST_GPU_COMPILE")}
  code = "import os, tars3d_mjx, jax; jax.numpy.zeros(1).block_until_ready(); print(os.environ['XLA_FLAGS'])"
  out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
  assert out.returncode == 0, out.stderr[-2000:]
  assert "--xla_gpu_enable_triton_gemm=false" in out.stdout


def test_the_evaluator_compiles_no_reset_and_its_unroll_once():
  """Brax's `Evaluator` under the training hooks: building it compiles nothing (Brax's own
  compiles and runs an env reset only to have buffers to donate), three evaluations compile the
  unroll once, and they score as Brax's own Evaluator does with the same key; the same with the
  first evaluation in a thread of its own (`first_evaluation_beside`), and with every one
  (`every_evaluation_beside`)."""
  from brax.envs import base as envs_base
  from brax.envs import training as env_training
  from brax.training import acting

  from tars3d_mjx import timing

  jnp = jax.numpy

  class Drift(envs_base.Env):
    """obs += action each step; reward: the action; done once obs passes 3 (a short episode)."""

    observation_size, action_size, backend = 2, 2, "none"

    def reset(self, rng):
      obs = jax.random.uniform(rng, (2,))
      zero = jnp.zeros(())
      return envs_base.State(None, obs, zero, zero, {"moved": zero})

    def step(self, state, action):
      obs = state.obs + action
      return state.replace(
        obs=obs,
        reward=action.sum(),
        done=(obs.sum() > 3.0).astype(jnp.float32),
        metrics={**state.metrics, "moved": obs.sum()},
      )

  env = env_training.wrap(Drift(), episode_length=6, action_repeat=1)

  def policy_fn(params):
    return lambda obs, key: (jnp.tanh(obs * params), {})

  compiles = [0]
  jax.monitoring.register_event_duration_secs_listener(
    lambda event, duration, **kw: compiles.__setitem__(0, compiles[0] + (event == timing.COMPILE_EVENT))
  )
  key, params = jax.random.PRNGKey(3), jnp.float32(0.7)
  jax.random.split(key, 5)  # the key split's own small program, compiled before counting
  results = {}
  for hooked in ("hooked", "first beside", "every beside", "brax"):
    before = compiles[0]
    if hooked == "brax":
      evaluator = acting.Evaluator(env, policy_fn, num_eval_envs=5, episode_length=6, action_repeat=1, key=key)
    else:
      with compat.evaluations_compiled_once(
        first_evaluation_beside=hooked == "first beside", every_evaluation_beside=hooked == "every beside"
      ):
        evaluator = acting.Evaluator(env, policy_fn, num_eval_envs=5, episode_length=6, action_repeat=1, key=key)
    built = compiles[0] - before
    runs = []
    for i in range(3):
      before = compiles[0]
      metrics = evaluator.run_evaluation(params, {})
      # An evaluation beside returns at once; its result is waited for here (the evaluations
      # beside each other: the next call waits for the one before it).
      beside = hooked == "every beside" or (hooked == "first beside" and i == 0)
      assert (compat.PENDING_EVALUATION in metrics) == beside, (hooked, i)
      if beside:
        assert len(metrics) == 1
        metrics = metrics[compat.PENDING_EVALUATION].result()
      runs.append((compiles[0] - before, metrics["eval/episode_reward"], metrics["eval/episode_moved"]))
    results[hooked] = built, runs
  for hooked in ("hooked", "first beside", "every beside"):
    built, runs = results[hooked]
    assert built == 0, built
    assert runs[0][0] >= 1 and runs[1][0] == runs[2][0] == 0, (hooked, runs)
    for (_, *mine), (_, *brax) in zip(runs, results["brax"][1], strict=True):
      np.testing.assert_allclose(mine, brax, rtol=1e-6)
  assert results["brax"][0] >= 1  # Brax's own compiles a reset
  # Every evaluation beside, called one after another without waiting (as between epochs): each
  # call waits for the one before it, and the scores are Brax's.
  with compat.evaluations_compiled_once(every_evaluation_beside=True):
    evaluator = acting.Evaluator(env, policy_fn, num_eval_envs=5, episode_length=6, action_repeat=1, key=key)
  pending = [evaluator.run_evaluation(params, {})[compat.PENDING_EVALUATION] for _ in range(3)]
  for p, (_, *brax) in zip(pending, results["brax"][1], strict=True):
    m = p.result()
    np.testing.assert_allclose([m["eval/episode_reward"], m["eval/episode_moved"]], brax, rtol=1e-6)


def test_a_failing_evaluation_beside_raises_where_its_result_is_asked_for():
  def fails():
    raise ValueError("no such policy")

  pending = compat.PendingEvaluation(fails)
  with pytest.raises(ValueError, match="no such policy"):
    pending.result()
  assert pending.done_at is not None
  assert compat.PendingEvaluation(lambda: {"eval/x": 1.0}).result() == {"eval/x": 1.0}


def _vmapped_brax_env():
  """A Brax env of one observation, vmapped as Brax's training wraps it."""
  from brax.envs import base, wrappers

  class Env(base.Env):
    def reset(self, rng):
      zero = jax.numpy.zeros(())
      return base.State(pipeline_state=None, obs=jax.random.normal(rng, (3,)), reward=zero, done=zero)

    def step(self, state, action):
      return state

    observation_size = 3
    action_size = 1
    backend = "mjx"

  return wrappers.training.VmapWrapper(Env())


def test_the_first_reset_compiles_in_a_thread_and_gives_the_same_state():
  import threading

  env = _vmapped_brax_env()
  keys = jax.random.split(jax.random.PRNGKey(3), 4).reshape(1, 4, 2)
  expected = jax.pmap(env.reset, axis_name="i")(keys)
  threads = []
  seen = threading.Thread.start

  def start(self):
    threads.append(self.name)
    return seen(self)

  original_pmap = jax.pmap
  with pytest.MonkeyPatch.context() as mp:
    mp.setattr(threading.Thread, "start", start)
    with compat.first_reset_beside() as resolve:
      placeholder = jax.pmap(env.reset, axis_name="i")(keys)
      # What Brax reads of it before the first epoch: shapes.
      assert isinstance(placeholder.obs, jax.ShapeDtypeStruct) and placeholder.obs.shape == (1, 4, 3)
      # Another pmap of the same reset (Brax's donated reset between epochs) is a plain one.
      again = jax.pmap(env.reset, axis_name="i")(keys)
      assert not isinstance(again.obs, jax.ShapeDtypeStruct)
      state = "training state"
      assert resolve((state, "other")) == (state, "other")
      resolved_state, env_state = resolve((state, placeholder))
      assert resolved_state is state
      np.testing.assert_array_equal(env_state.obs, expected.obs)
      assert resolve((state, placeholder))[1] is placeholder  # swapped once
  assert threads == ["tars3d-first-reset"]
  assert jax.pmap is original_pmap


def test_a_first_reset_whose_thread_fails_runs_as_brax_runs_it(monkeypatch):
  """Where the lowered reset's compile (or call) fails in the thread, the first epoch gets the
  state from Brax's own pmapped call."""
  env = _vmapped_brax_env()
  keys = jax.random.split(jax.random.PRNGKey(5), 4).reshape(1, 4, 2)
  expected = jax.pmap(env.reset, axis_name="i")(keys)

  def refuse(self, *args, **kwargs):
    raise RuntimeError("this executable takes global arrays")

  with compat.first_reset_beside() as resolve:
    monkeypatch.setattr(jax.stages.Lowered, "compile", refuse)
    placeholder = jax.pmap(env.reset, axis_name="i")(keys)
    _, env_state = resolve(("training state", placeholder))
  np.testing.assert_array_equal(env_state.obs, expected.obs)


def test_a_first_reset_that_does_not_trace_raises_at_its_call():
  env = _vmapped_brax_env()
  keys = jax.numpy.zeros((1, 4, 3), dtype=jax.numpy.uint32)  # not keys: the trace fails at once
  with compat.first_reset_beside():
    with pytest.raises((TypeError, ValueError)):
      jax.pmap(env.reset, axis_name="i")(keys)


def test_the_evaluation_reuses_the_traces_of_the_pmapped_training():
  """JAX reuses a jitted function's trace (the env's reset forward and physics step) only under
  the same axis context: the evaluation, pmapped under Brax's training axis, traces nothing that
  Brax's pmapped first reset traced, where a plain `jit` of it would trace that again."""
  from brax.envs import base as envs_base
  from brax.envs import training as env_training
  from brax.training import acting
  from brax.training.agents.ppo import train as ppo_train

  jnp = jax.numpy
  traces = [0]

  @jax.jit
  def forward(x):  # as the env's jitted reset forward: called by every program that resets
    traces[0] += 1
    return 2.0 * x

  class Toy(envs_base.Env):
    observation_size, action_size, backend = 2, 2, "none"

    def reset(self, rng):
      zero = jnp.zeros(())
      return envs_base.State(None, forward(jax.random.uniform(rng, (2,))), zero, zero, {"moved": zero})

    def step(self, state, action):
      obs = state.obs + action
      return state.replace(obs=obs, reward=action.sum(), metrics={**state.metrics, "moved": obs.sum()})

  env = env_training.wrap(Toy(), episode_length=4, action_repeat=1)
  key = jax.random.PRNGKey(0)
  jax.pmap(env.reset, axis_name=ppo_train._PMAP_AXIS_NAME).lower(jax.random.split(key, 2)[None])  # Brax's first reset
  assert traces == [1]
  policy_fn = lambda params: lambda obs, key: (jnp.tanh(obs * params), {})
  with compat.evaluations_compiled_once():
    evaluator = acting.Evaluator(env, policy_fn, num_eval_envs=2, episode_length=4, action_repeat=1, key=key)
  evaluator._unroll.lower(jnp.ones(()), key)
  assert traces == [1]
  eval_env = env_training.EvalWrapper(env)
  jax.jit(lambda key: eval_env.reset(jax.random.split(key, 2))).lower(key)  # the same reset, jitted
  assert traces == [2]
