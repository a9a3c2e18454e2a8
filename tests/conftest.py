"""Shared fixtures: each env and each jitted function is built once per test session."""

import contextlib
import fcntl
import functools
import os
import tempfile

import jax
import pytest

import tars3d_mjx
from tars3d_mjx import compat

_SESSION_CACHE = "TARS3D_TEST_SESSION_CACHE"

# The servo-bus emulator answers from a process of its own, which a loaded machine (CI's 2 shared
# cores) can keep waiting past the SDK's timeout at the robot's 2 ms latency timer (2 x 2 + 2 ms
# plus the bytes). Backends on the emulator use the USB adapter's default timer: 34 ms to answer.
EMULATOR_LATENCY_TIMER_MS = 16.0

# One persistent compilation cache for the session, this process and the processes it starts
# (pytest-xdist's workers, the killed training run, the CLI, the notebook's kernel): a program
# compiled once loads in the others. A fresh folder each session, so a test never passes on a
# program compiled by older code; xdist's workers take the folder their controller made.
if not (os.environ.get("PYTEST_XDIST_WORKER") and os.environ.get(_SESSION_CACHE)):
  os.environ[_SESSION_CACHE] = tempfile.mkdtemp(prefix="tars3d-test-jax-cache-")
os.environ[compat.CACHE_ENV] = os.environ[_SESSION_CACHE]
compat.enable_compilation_cache(os.environ[compat.CACHE_ENV])

# TARS3D_TEST_COMPILE_LOG=FILE: one line per XLA compilation (or persistent-cache load) in the
# test processes, with its test, function and seconds: where the suite's time goes.
if os.environ.get("TARS3D_TEST_COMPILE_LOG"):
  from jax import monitoring

  def _log_compile(event, duration, fun_name="?", **_):
    if event == "/jax/core/compile/backend_compile_duration":
      test = os.environ.get("PYTEST_CURRENT_TEST", "(collection)").rsplit(" ", 1)[0]
      with open(os.environ["TARS3D_TEST_COMPILE_LOG"], "a") as f:
        f.write(f"{duration:.2f}\t{os.getpid()}\t{test}\t{fun_name}\n")

  monitoring.register_event_duration_secs_listener(_log_compile)

NUM_ENVS = 4
TINY_RUN_PPO = {"num_evals": 4, "num_timesteps": 480}  # 3 epochs of 160 steps


@functools.lru_cache(maxsize=None)
def compiled(name: str):
  """(env, jit(vmap(reset)), jit(vmap(step))) for env `name` with default config."""
  env = tars3d_mjx.make_env(name)
  return env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


@pytest.fixture(scope="session")
def compiled_env():
  return compiled


@pytest.fixture(scope="session")
def tiny_roll_run(tmp_path_factory):
  """A `roll` run of the tiny config (it compiles and runs; it does not learn), trained once per
  test session: the source for export, evaluation, timing and --init-from tests. Three epochs
  of the tiny config's 160 steps: the third shows that nothing compiles after the second."""
  from tars3d_mjx import training

  run_dir = tmp_path_factory.mktemp("runs") / "tiny_roll"
  training.train("roll", run_dir, ppo_overrides=TINY_RUN_PPO, size="tiny", progress=False)
  return run_dir


def _realtime(item) -> bool:
  return item is not None and item.get_closest_marker("realtime") is not None


@pytest.hookimpl(tryfirst=True)  # before xdist's own hook reads the groups
def pytest_collection_modifyitems(config, items):
  """Under pytest-xdist (`--dist loadgroup`), the tests of the session's tiny run share one
  worker, which trains it once, and the real-time tests share another."""
  for item in items:
    if _realtime(item):
      item.add_marker(pytest.mark.xdist_group("realtime"))
    elif "tiny_roll_run" in getattr(item, "fixturenames", ()):
      item.add_marker(pytest.mark.xdist_group("tiny_run"))


@contextlib.contextmanager
def _flock(path: str, mode: int):
  with open(path, "a") as f:
    fcntl.flock(f, mode)
    try:
      yield
    finally:
      fcntl.flock(f, fcntl.LOCK_UN)


_held: list = []  # the real-time lock (an ExitStack) while held, from one real-time test to the next


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
  """A test marked `realtime` (the servo bus at 100 Hz against its emulator process) runs with
  no other test running beside it: under pytest-xdist, the other workers' tests (compilation,
  training subprocesses) would take the cores its deadlines need. The other tests share a lock
  that the real-time tests take alone, from the first of a worker's run of them to its last; a
  turnstile in front of it lets a waiting real-time test in before the next shared one (flock
  alone would let shared holders overtake it for ever). Set-up and teardown are inside the lock:
  the session's fixtures train and compile there."""
  if not os.environ.get("PYTEST_XDIST_WORKER"):
    return (yield)
  room = os.path.join(os.environ[_SESSION_CACHE], "realtime.lock")
  turnstile = room + ".turnstile"
  if _realtime(item):
    if not _held:
      locks = contextlib.ExitStack()
      locks.enter_context(_flock(turnstile, fcntl.LOCK_EX))
      locks.enter_context(_flock(room, fcntl.LOCK_EX))
      _held.append(locks)
    try:
      return (yield)
    finally:
      if not _realtime(nextitem):
        _held.pop().close()
  with _flock(turnstile, fcntl.LOCK_EX):
    pass
  with _flock(room, fcntl.LOCK_SH):
    return (yield)


def privileged_policy(env, cfg, seed: int = 5):
  """(network, (normaliser, policy, value) params, key, numpy rng) of a freshly initialised
  asymmetric actor-critic for a randomized `env`, its normaliser fed one batch of noise."""
  from brax.training.acme import running_statistics
  import numpy as np

  from tars3d_mjx import ppo_config

  network = ppo_config.make_network_factory(cfg, privileged_critic=True)(
    env.observation_size, env.action_size, preprocess_observations_fn=running_statistics.normalize
  )
  key = jax.random.PRNGKey(seed)
  shapes = {k: jax.ShapeDtypeStruct(v, np.float32) for k, v in env.observation_size.items()}
  rng = np.random.default_rng(2)
  batch = {k: rng.normal(1.0, 2.0, (64,) + v).astype(np.float32) for k, v in env.observation_size.items()}
  stats = running_statistics.update(running_statistics.init_state(shapes), batch)
  return network, (stats, network.policy_network.init(key), network.value_network.init(key)), key, rng
