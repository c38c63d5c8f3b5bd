"""The training env: a task vmapped over the whole env batch, with time-outs, the final
observation of each episode and automatic resets."""

from __future__ import annotations

import jax
from brax.envs.base import Wrapper
from brax.envs.wrappers import training as brax_training


class FinalObsWrapper(Wrapper):
  """Keeps the observation of the step before Brax's AutoResetWrapper replaces it with
  the reset observation, as info['final_obs']: V(s_T) of a time-out needs it."""

  def reset(self, rng):
    state = self.env.reset(rng)
    state.info["final_obs"] = state.obs
    return state

  def step(self, state, action):
    state = self.env.step(state, action)
    state.info["final_obs"] = state.obs
    return state


def physics_impl(env) -> str | None:
  """The MJX backend `env` runs, 'jax' or 'warp' (what its physics.impl 'auto' resolved
  to on this machine); None for an env without MJX physics settings."""
  return getattr(getattr(getattr(env, "config", None), "physics", None), "impl", None)


def randomization_keys(seed: int, first_env: int, num_envs: int) -> jax.Array:
  """The domain-randomisation keys of envs first_env .. first_env + num_envs - 1: env i
  gets the same key whatever the batch it is in (a run of later seeds, `seed_offset`,
  randomises its envs as a larger run's later seeds do)."""
  keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), 1), first_env + num_envs)
  return keys[first_env:]


def wrap_env(env, episode_length: int, num_envs_total: int, seed: int = 0, first_env: int = 0):
  """env -> (DomainRandomization)Vmap -> Episode(time-out) -> FinalObs -> AutoReset.
  With domain randomisation every one of the num_seeds * num_envs envs gets its own
  model (so seeds see different slices); `first_env` is the index of the batch's first
  env among all seeds' (seed_offset * num_envs)."""
  if hasattr(env, "for_batch"):
    env = env.for_batch(num_envs_total)
  randomization_fn = getattr(env, "randomization_fn", None)
  if randomization_fn is None:
    wrapped = brax_training.VmapWrapper(env)
  else:
    rng = randomization_keys(seed, first_env, num_envs_total)
    wrapped = brax_training.DomainRandomizationVmapWrapper(
        env, lambda sys: randomization_fn(sys, rng))
  wrapped = brax_training.EpisodeWrapper(wrapped, episode_length, action_repeat=1)
  return brax_training.AutoResetWrapper(FinalObsWrapper(wrapped))


def episode_length(wrapped_env) -> int:
  """The time-out of a `wrap_env` env, in env steps."""
  env = wrapped_env
  while not isinstance(env, brax_training.EpisodeWrapper):
    env = env.env
  return int(env.episode_length)


def stagger_episodes(env_state, rng: jax.Array, length: int, first_env: int = 0):
  """Fresh env states (`wrap_env`'s reset) with each env's time-out clock at a uniform
  draw in [0, length), as rsl_rl's `init_at_random_ep_len`. With every clock at 0, the
  envs that do not fall all time out together, every episode length, and the episode
  metrics swing with them for several episode lengths; staggered, the time-outs are
  spread out as in a run that has trained for a while. The episodes so cut short all
  end within one episode length; the episode metrics count them as they are. Env i's
  clock is drawn from its own key (`first_env` as in `randomization_keys`), so a run of
  later seeds staggers its envs as a larger run does."""
  def stagger(state, key):
    steps = state.info["steps"]
    keys = jax.random.split(key, first_env + steps.shape[0])[first_env:]
    clocks = jax.vmap(lambda k: jax.random.randint(k, (), 0, length))(keys).astype(steps.dtype)
    return state.replace(info={**state.info, "steps": clocks})
  shardings = jax.tree.map(lambda x: x.sharding, env_state)
  return jax.jit(stagger, out_shardings=shardings)(env_state, rng)
