"""Compatibility with the libraries' versions this project pins, in one place.

- Brax 0.14.2's PPO (`brax/training/agents/ppo/train.py`) and `brax/training/pmap.py` call
  `jax.device_put_replicated`, which jax 0.10 removed (accessing it raises
  `AttributeError: jax.device_put_replicated is deprecated; use jax.device_put instead`; brax
  issue #671). `install()` puts back an equivalent built on `jax.device_put` with a
  `NamedSharding` over the devices, and does nothing where jax still has the function.
- Brax keeps its PPO `TrainingState` inside `ppo.train` and restores only parameters from a
  checkpoint (brax issue #655). `training_state_hook` reads and replaces the whole state where
  Brax 0.14.2's epoch loop passes it through the module-level `_strip_weak_type`, once before
  and once after each epoch. That function is private, so the hook checks the Brax version.
- Brax's `ppo.train` compiles and runs its first reset of the envs before it traces anything
  else, though nothing reads more than the state's shapes until the first epoch:
  `first_reset_beside` (within `training_state_hook`) compiles and runs it in a thread.
- MuJoCo's `mujoco.mjx` prints "Failed to import warp" twice on import when the optional
  `warp-lang` is not installed; `import_mjx()` imports it with that message kept quiet.
- MJX 3.17's JAX implementation keeps its contacts and constraint forces in `Data._impl`,
  which the public `mjx.Data` does not expose (`mjx.get_data` copies them into a C `MjData`,
  one env at a time, off the device); `mjx_contact_solution` reads them there.
- XLA's CPU fusion emitters compile MJX's programs about twice as slowly as its older code
  generation: `tars3d_mjx/__init__.py` (`_fast_cpu_compile`) selects the older one where the
  installed jaxlib's XLA has the flag.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import io
import sys
import threading
import time
import types

import jax
import jax.numpy as jnp
import numpy as np

BRAX_VERSION_HOOKED = "0.14.2"  # the Brax whose PPO loop `training_state_hook` was written against


def import_mjx():
  """`mujoco.mjx`, imported without its stdout notice about the optional Warp backend."""
  if "mujoco.mjx" not in sys.modules and importlib.util.find_spec("warp") is None:
    with contextlib.redirect_stdout(io.StringIO()):
      import mujoco.mjx  # noqa: F401
  from mujoco import mjx

  return mjx


def mjx_contact_solution(data):
  """(efc_address [contacts], efc_force [rows], friction [contacts, 5]) of one MJX Data (JAX
  implementation): each candidate contact's first constraint row, the solver's force on every
  row, and each contact's friction coefficients."""
  impl = data._impl
  return impl.contact.efc_address, impl.efc_force, impl.contact.friction


# Brax's PPO pmaps its epochs over this axis name (brax.training.agents.ppo.train._PMAP_AXIS_NAME).
BRAX_PMAP_AXIS = "i"


@functools.lru_cache(maxsize=None)
def _pmap_layout(devices: tuple, axis_name: str):
  """The sharding `jax.pmap` gives its outputs on `devices`, read off a trivial pmap."""
  return jax.pmap(lambda x: x, axis_name=axis_name, devices=list(devices))(jnp.zeros((len(devices),))).sharding


CACHE_ENV = "TARS3D_COMPILE_CACHE"  # a folder for JAX's persistent compilation cache, or "off"


def default_cache_dir() -> str | None:
  """Where compiled programs are kept between runs: $TARS3D_COMPILE_CACHE, else a per-user
  folder (~/.cache/tars3d/jax, under $XDG_CACHE_HOME where set); None when it is "off"."""
  import os
  import pathlib

  value = os.environ.get(CACHE_ENV)
  if value is not None:
    return None if value.strip().lower() in ("", "off", "0", "false", "none") else value
  root = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
  return str(root / "tars3d" / "jax")


# Programs that compile faster than this are not written to the cache. All of them are: a warm
# start of the tiny roll config on 2 CPU cores spent 3.5 s compiling or loading its programs with
# every one cached, 5.8 s with those under 1 s left out.
CACHE_MIN_COMPILE_S = 0.0


def enable_compilation_cache(path: str | None) -> bool:
  """JAX's persistent compilation cache in `path` (None: leave it off): a second run of the
  same config loads the training, evaluation and env programs instead of compiling them."""
  if path is None:
    return False
  jax.config.update("jax_compilation_cache_dir", str(path))
  jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
  jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
  return True


def device_put_replicated(x, devices):
  """Each leaf of `x` stacked len(devices) times along a new axis 0, one copy per device.

  The arrays get the layout of Brax PPO's own pmap outputs, and no weak types: a jitted
  function called first with Brax's initial state and then with the states its epochs return
  (the evaluator, the epoch itself) sees one layout and compiles once, not once per layout."""
  devices = list(devices)
  sharding = _pmap_layout(tuple(devices), BRAX_PMAP_AXIS)

  def put(leaf):
    # Stacked in numpy (a numpy array has no weak type), so that nothing compiles: on a GPU each
    # small eager program takes a compilation of its own, per leaf shape.
    host = np.asarray(leaf, dtype=jax.dtypes.canonicalize_dtype(np.result_type(leaf)))
    return jax.device_put(np.broadcast_to(host[None], (len(devices),) + host.shape), sharding)

  return jax.tree_util.tree_map(put, x)


def has_native_device_put_replicated() -> bool:
  try:
    jax.device_put_replicated  # noqa: B018  (jax 0.10 raises AttributeError on access)
  except AttributeError:
    return False
  return getattr(jax.device_put_replicated, "__module__", "") != __name__


def install() -> bool:
  """Restore `jax.device_put_replicated` if this jax lacks it; True if the shim was installed."""
  if has_native_device_put_replicated():
    return False
  jax.device_put_replicated = device_put_replicated
  return True


def check_brax_version(version: str | None = None) -> None:
  """Fail with a clear message where the installed Brax is not the one the hook was written for."""
  if version is None:
    import importlib.metadata

    version = importlib.metadata.version("brax")
  if version != BRAX_VERSION_HOOKED:
    raise RuntimeError(
      f"tars3d's resumable training hooks into Brax {BRAX_VERSION_HOOKED}'s PPO loop "
      f"(brax.training.agents.ppo.train._strip_weak_type); the installed Brax is {version}. "
      f"Install brax=={BRAX_VERSION_HOOKED} (pyproject.toml pins it) or port tars3d_mjx/compat.py."
    )


@contextlib.contextmanager
def training_state_hook(
  tap, first_evaluation_beside: bool = False, every_evaluation_beside: bool = False, reset_beside: bool = True
):
  """Within the block, Brax PPO's epoch loop passes (training_state, env_state[, metrics])
  through `tap(original, tree)` before and after each epoch; `tap` returns the tree to use.
  `first_evaluation_beside`, `every_evaluation_beside`: see `evaluations_compiled_once`;
  `reset_beside`: see `first_reset_beside`."""
  check_brax_version()
  from brax.training.agents.ppo import train as ppo_train

  original = ppo_train._strip_weak_type
  with contextlib.ExitStack() as stack:
    resolve = stack.enter_context(first_reset_beside()) if reset_beside else (lambda tree: tree)
    ppo_train._strip_weak_type = lambda tree: tap(original, resolve(tree))
    stack.callback(setattr, ppo_train, "_strip_weak_type", original)
    stack.enter_context(evaluations_compiled_once(first_evaluation_beside, every_evaluation_beside))
    stack.enter_context(training_metrics_on_host())
    yield


class _ResetBeside:
  """`jax.pmap(env.reset)` whose call traces the reset at once, compiles and runs it in a thread,
  and returns the state's shapes (`first_reset_beside`)."""

  def __init__(self, pmapped):
    self._pmapped = pmapped
    self.placeholder = None  # the tree of ShapeDtypeStructs the call returned
    self.pending: PendingEvaluation | None = None

  def __call__(self, keys):
    # Traced here: Brax's randomization wrapper traces the env by setting the shared env's `sys`.
    lowered = self._pmapped.lower(keys)
    shapes = getattr(lowered, "out_info", None)
    if shapes is None:  # a jax whose lowered pmap does not tell its outputs: Brax's order
      return lowered.compile()(keys)
    self._keys = keys
    self.pending = PendingEvaluation(lambda: lowered.compile()(keys), name="tars3d-first-reset")
    self.placeholder = jax.tree_util.tree_map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype), shapes)
    return self.placeholder

  def resolve(self, tree):
    """`tree` with the placeholder state replaced by the reset's result (waiting for it)."""
    if self.placeholder is None or not (isinstance(tree, tuple) and len(tree) == 2 and tree[1] is self.placeholder):
      return tree
    self.placeholder = None
    try:
      state = self.pending.result()
    except Exception:
      # Brax's own call, here in the epoch loop's thread: where the lowered program's compile or
      # call fails (a jax whose pmap executables take other inputs), it runs the reset as Brax
      # would; an error of the reset itself is raised again from here.
      state = self._pmapped(self._keys)
    return tree[0], state


def _is_env_reset(fun) -> bool:
  from brax.envs import base

  return getattr(fun, "__name__", None) == "reset" and isinstance(getattr(fun, "__self__", None), base.Env)


@contextlib.contextmanager
def first_reset_beside():
  """Within the block, Brax PPO's first reset of the training envs compiles beside what follows.

  Brax 0.14.2's `ppo.train` starts with `jax.pmap(env.reset)(keys)`: the reset of every env is
  traced, compiled and run before the networks, the evaluation and the training epoch are even
  traced, though what comes next reads only the state's shapes until the first epoch runs. Its
  compilation is the longest of the start-up (18 s of 51-63 s on an H200's host). Here that first
  `jax.pmap(env.reset)` returns a function that traces the reset at once, compiles and runs it in
  a thread, and returns the state's shapes (`jax.ShapeDtypeStruct`s, all Brax reads of it); the
  yielded `resolve(tree)` swaps the real state in where the epoch loop first passes
  `(training_state, env_state)` through `_strip_weak_type`, waiting for the thread. The same
  program and keys as Brax's, so the same state. One process only (a multi-host run keeps Brax's
  order)."""
  original = jax.pmap
  lazy: list[_ResetBeside] = []

  def pmap(fun, *args, **kwargs):
    pmapped = original(fun, *args, **kwargs)
    # Across processes a lowered pmap's executable takes global arrays, not the host's keys (jax's
    # pmap.lower says so): there, Brax's order.
    if lazy or args or set(kwargs) != {"axis_name"} or not _is_env_reset(fun) or jax.process_count() > 1:
      return pmapped
    lazy.append(_ResetBeside(pmapped))
    return lazy[0]

  def resolve(tree):
    return lazy[0].resolve(tree) if lazy else tree

  jax.pmap = pmap
  try:
    yield resolve
  finally:
    jax.pmap = original
    if lazy and lazy[0].pending is not None:
      lazy[0].pending.wait()  # a training that never ran an epoch leaves no compilation behind


PENDING_EVALUATION = "eval/pending"  # the key of the metrics of an evaluation still running


class PendingEvaluation:
  """An evaluation (or another call: the first reset) running in a thread of its own; `result()`
  waits for what it returns."""

  def __init__(self, run, name: str = "tars3d-evaluation"):
    self._metrics, self._error = None, None
    self.started_at = time.time()
    self.done_at: float | None = None  # time.time() when it finished
    self._thread = threading.Thread(target=self._run, args=(run,), name=name, daemon=True)
    self._thread.start()

  def wait(self) -> None:
    """Waits for the call to end, its error (if any) left for `result()`."""
    self._thread.join()

  def _run(self, run) -> None:
    try:
      self._metrics = run()
    except BaseException as error:  # raised again in the thread that asks for the result
      self._error = error
    self.done_at = time.time()

  def result(self) -> dict:
    self._thread.join()
    if self._error is not None:
      raise self._error
    return self._metrics


@contextlib.contextmanager
def evaluations_compiled_once(first_evaluation_beside: bool = False, every_evaluation_beside: bool = False):
  """Within the block, Brax's `Evaluator` compiles its evaluation once, and its env reset never.

  With `first_evaluation_beside`, an Evaluator's first `run_evaluation` (Brax's evaluation of
  the starting policy, before any training) runs in a thread and returns at once
  `{PENDING_EVALUATION: PendingEvaluation}`: compiling the 1000-step evaluation unroll no
  longer holds up compiling and running the first training epoch, which needs nothing from it.
  The next `run_evaluation` waits for it first, so the evaluations still run one after another,
  with the same keys as without. `every_evaluation_beside` (it implies the first) does the same
  for every evaluation: each runs beside the next epoch instead of before it; the caller waits
  for the last one.

  Brax's `Evaluator` donates an env state to its jitted unroll (first one its `__init__` makes
  by compiling and running a reset of its own, then the one the previous evaluation returned),
  though the unroll resets the envs itself and reads nothing of that state. The donated state
  came in two argument layouts (uncommitted, then committed with a weak-typed field), so the
  second evaluation compiled the whole 1000-step unroll again. Here the unroll takes only the
  policy and the key and returns only the metrics `run_evaluation` reads: one program, compiled
  once, and no state of the evaluator's own to build (Brax compiles and runs a reset for it),
  run under Brax's training axis (`_eval_unroll`). The same evaluation as Brax 0.14.2's
  (`brax/training/acting.py`)."""
  from brax import envs
  from brax.training import acting

  original = acting.Evaluator.__init__

  def init(self, eval_env, eval_policy_fn, num_eval_envs, episode_length, action_repeat, key):
    self._key = key
    self._eval_walltime = 0.0
    eval_env = envs.training.EvalWrapper(eval_env)
    self._eval_state_to_donate = None  # `run_evaluation` keeps each evaluation's final state here

    def generate_eval_unroll(policy_params, key):
      eval_first_state = eval_env.reset(jax.random.split(key, num_eval_envs))
      last = acting.generate_unroll(
        eval_env, eval_first_state, eval_policy_fn(policy_params), key, unroll_length=episode_length // action_repeat
      )[0]
      return last.info["eval_metrics"]

    unroll = self._unroll = _eval_unroll(generate_eval_unroll)
    self._generate_eval_unroll = lambda _state, params, key: _last_state(unroll(params, key))
    self._steps_per_unroll = episode_length * num_eval_envs
    if first_evaluation_beside or every_evaluation_beside:
      self.run_evaluation = _Beside(self, every=every_evaluation_beside)

  acting.Evaluator.__init__ = init
  try:
    yield
  finally:
    acting.Evaluator.__init__ = original


def _eval_unroll(generate):
  """`generate(policy_params, key)` (the evaluation unroll, returning its metrics) as one jitted
  program named after it, run as a pmap over one device under Brax's training axis name. JAX
  reuses the trace of a jitted function (the env's reset forward) only under the same axis
  context, so a plain `jit` of the evaluation traced it once more beside Brax's pmapped reset:
  seconds of start-up."""
  from brax.training.agents.ppo import train as ppo_train

  axis = getattr(ppo_train, "_PMAP_AXIS_NAME", "i")
  pmapped = jax.pmap(generate, axis_name=axis, in_axes=(None, 0), devices=jax.local_devices()[:1])

  @functools.wraps(generate)
  def unroll(policy_params, key):
    return jax.tree_util.tree_map(lambda x: x[0], pmapped(policy_params, key[None]))

  return jax.jit(unroll)


def _last_state(eval_metrics):
  """The evaluation's last state as Brax's `run_evaluation` reads it: only its metrics."""
  return types.SimpleNamespace(info={"eval_metrics": eval_metrics})


class _Beside:
  """`Evaluator.run_evaluation` whose first call (`every`: each call) runs in a thread
  (`evaluations_compiled_once`)."""

  def __init__(self, evaluator, every: bool = False):
    self._evaluator = evaluator
    self._every = every
    self._started = False
    self._pending: PendingEvaluation | None = None  # the evaluator's running evaluation

  def __call__(self, policy_params, training_metrics, aggregate_episodes=True):
    from brax.training import acting

    evaluator = self._evaluator
    run = functools.partial(
      acting.Evaluator.run_evaluation, evaluator, policy_params, training_metrics, aggregate_episodes
    )
    if not self._started:
      self._started = True
      # Traced here, compiled and run in the thread: Brax's randomization wrapper traces the env by
      # setting the shared env's `sys` to a tracer, so two traces at once would mix their models.
      lowered = evaluator._unroll.lower(policy_params, evaluator._key)

      def compile_and_run():
        compiled = lowered.compile()
        evaluator._generate_eval_unroll = lambda _state, params, key: _last_state(compiled(params, key))
        return run()

      self._pending = PendingEvaluation(compile_and_run)
      return {PENDING_EVALUATION: self._pending}
    if self._pending is not None:  # the evaluator's key and donated state are the running evaluation's until it ends
      self._pending, pending = None, self._pending
      pending.result()
    if self._every:  # compiled by the first call: nothing is traced in the thread
      self._pending = PendingEvaluation(run)
      return {PENDING_EVALUATION: self._pending}
    return run()


@contextlib.contextmanager
def training_metrics_on_host():
  """Within the block, Brax's live training metrics (`log_training_metrics=True`) are reduced in
  numpy.

  Brax's `EpisodeMetricsLogger.update_episode_metrics` receives the unroll's episode metrics from
  a host callback as jax arrays and selects the finished episodes with a boolean mask: an
  indexing whose result shape is the number of episodes that ended, so JAX compiled a new gather
  for every count it had not seen (dozens of programs per epoch). As numpy arrays the same
  selection compiles nothing."""
  from brax.training import logger

  original = logger.EpisodeMetricsLogger.update_episode_metrics

  def update(self, episode_metrics, dones, train_metrics):
    on_host = lambda tree: jax.tree_util.tree_map(np.asarray, tree)
    return original(self, on_host(episode_metrics), on_host(dones), on_host(train_metrics))

  logger.EpisodeMetricsLogger.update_episode_metrics = update
  try:
    yield
  finally:
    logger.EpisodeMetricsLogger.update_episode_metrics = original
