"""One `rollout()` for every loop over `env.step`: evaluation, video, benchmarks, tests."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax


@dataclasses.dataclass(frozen=True)
class NetworkPolicy:
  """A trained policy: `apply(params, obs) -> action` and its `params`; called as `policy(obs)`.

  `jit_with_policy` hands the params to the compiled program as an argument, not as constants
  folded into it, so one program serves every checkpoint of a network shape: a sweep's points,
  a run's checkpoints and the robustness cases compile once, and JAX's persistent compilation
  cache finds the program again in the next process."""

  apply: Callable
  params: Any

  def __call__(self, obs):
    return self.apply(self.params, obs)

  def bind(self, params) -> Callable:
    return lambda obs: self.apply(params, obs)


def jit_with_policy(fn: Callable, policy: Callable) -> Callable:
  """`jax.jit` of `fn(policy, *args)`, called as `(*args)`: a `NetworkPolicy`'s params are an
  argument of the program; any other policy (a controller) is traced into it."""
  if isinstance(policy, NetworkPolicy):
    jitted = jax.jit(lambda params, *args: fn(policy.bind(params), *args))
    return lambda *args: jitted(policy.params, *args)
  return jax.jit(lambda *args: fn(policy, *args))


def rollout(
  env, policy: Callable, state, num_steps: int, record: Callable | None = None, memory: Any = None, batched: bool = True
):
  """`num_steps` control steps of `env` from `state` under `policy`, as one `lax.scan`.

  `policy(obs) -> action`, or with `memory` (e.g. a controller's phase, or a PRNG key)
  `policy(obs, memory) -> (action, memory)`. `batched`: `state` holds a batch of envs
  ([num_envs, ...], stepped with `jax.vmap(env.step)`), else one env. Returns (the last state,
  `record(state)` after every step stacked along a new leading axis [num_steps, ...], or None).
  Episodes are not reset: a done env keeps stepping, so callers mask with `state.done`.
  """
  step = jax.vmap(env.step) if batched else env.step

  def body(carry, _):
    s, mem = carry
    if memory is None:
      action = policy(s.obs)
    else:
      action, mem = policy(s.obs, mem)
    s = step(s, action)
    return (s, mem), (record(s) if record is not None else None)

  (state, _), records = jax.lax.scan(body, (state, memory), None, length=num_steps)
  return state, records
