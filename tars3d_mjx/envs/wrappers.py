"""The training wrappers `ppo.train` puts around an env (`ppo_config.ppo_train_kwargs` passes
`wrap` as its `wrap_env_fn`): Brax's, with an auto-reset that restores only the physics state.

Brax's `AutoResetWrapper` keeps the whole first `mjx.Data` of every env in `info` and, after each
step, selects between it and the stepped `Data` field by field: every derived array (contacts,
constraint Jacobians, forces) is carried through the unroll and selected in every control step,
though `mjx.step` recomputes all of them from the state. An env that names the fields its steps
read of a state (`STATE_FIELDS`: what `mjx.step` carries over plus what the env reads of the
state it starts from) is auto-reset on those fields alone; what follows is the same episode, as
the next `mjx.step` recomputes the rest (`tests/test_envs.py` steps both wrappers through
resets). An env without `STATE_FIELDS` (Brax's own, e.g. `ant`) gets Brax's wrappers unchanged.
"""

from __future__ import annotations

from brax.envs.wrappers import training as brax_training
import jax
import jax.numpy as jnp

FIRST_STATE = "first_state_fields"  # the info key of the reset state's fields


def _where_done(done):
  """Brax's `AutoResetWrapper` selection: the reset value where `done`, for arrays with a batch axis."""

  def select(first, now):
    if done.shape and done.shape[0] != first.shape[0]:
      return now
    d = jnp.reshape(done, [first.shape[0]] + [1] * (len(first.shape) - 1)) if done.shape else done
    return jnp.where(d, first, now)

  return select


class AutoResetStateFields(brax_training.AutoResetWrapper):
  """Brax's `AutoResetWrapper` that keeps and puts back only `fields` of the pipeline state (and
  the whole first observation)."""

  def __init__(self, env, fields: tuple[str, ...]):
    super().__init__(env)
    if not fields:
      raise ValueError("AutoResetStateFields needs at least one pipeline-state field to restore")
    self._fields = tuple(fields)

  def reset(self, rng: jax.Array):
    state = self.env.reset(rng)
    data = state.pipeline_state
    state.info[FIRST_STATE] = {name: getattr(data, name) for name in self._fields}
    state.info["first_obs"] = state.obs
    return state

  def step(self, state, action: jax.Array):
    if "steps" in state.info:
      steps = state.info["steps"]
      state.info.update(steps=jnp.where(state.done, jnp.zeros_like(steps), steps))
    state = state.replace(done=jnp.zeros_like(state.done))
    state = self.env.step(state, action)
    select = _where_done(state.done)
    first = state.info[FIRST_STATE]
    data = state.pipeline_state
    data = data.replace(**{name: select(first[name], getattr(data, name)) for name in self._fields})
    obs = jax.tree_util.tree_map(select, state.info["first_obs"], state.obs)
    return state.replace(pipeline_state=data, obs=obs)


def state_fields(env) -> tuple[str, ...] | None:
  """The pipeline-state fields an env's auto-reset must restore, or None (Brax's auto-reset)."""
  return getattr(getattr(env, "unwrapped", env), "STATE_FIELDS", None)


def wrap(env, episode_length: int = 1000, action_repeat: int = 1, randomization_fn=None):
  """Brax's `envs.training.wrap` (vmap or domain randomization, episode length, auto-reset), its
  auto-reset swapped for `AutoResetStateFields` for an env that names its `STATE_FIELDS`."""
  wrapped = brax_training.wrap(env, episode_length, action_repeat, randomization_fn)
  fields = state_fields(env)
  return AutoResetStateFields(wrapped.env, fields) if fields else wrapped
