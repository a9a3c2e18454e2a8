"""One `rollout()` for every loop over `env.step`: evaluation, video, benchmarks, tests."""

from __future__ import annotations

from typing import Any, Callable

import jax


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
