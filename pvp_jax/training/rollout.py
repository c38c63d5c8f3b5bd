"""The training rollout: num_steps steps of the vmapped env for all seeds in one
lax.scan, recording what GAE, the PPO update and the SRL batch need."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from pvp_jax import ppo
from pvp_jax.training.state import TrainState


class Rollout:
  """The Trainer's rollout (reads config, net, method, wrapped_env, the observation
  inputs and the env sharding of the Trainer)."""

  def _seed_view(self, tree):
    """[S*N, ...] -> [S, N, ...] (env axis sharded)."""
    tree = jax.tree.map(lambda x: x.reshape((self.num_seeds, self.num_envs) + x.shape[1:]), tree)
    return self._constrain_envs(tree, axis=1)

  def _act(self, learner, obs, rng, student_acts):
    """Per seed: raw obs dict [N, ...] -> (action, log_prob, mean, value). The PPO
    policy samples; with `student_acts` (tsd phase 2) the student's mean action is
    taken instead (DAgger data collection)."""
    nobs = self.normalize(learner.obs_norm, obs)
    mean = self.net.policy_mean(learner.params, self.actor_input(nobs))
    log_std = learner.params["log_std"]
    action = mean + jnp.exp(log_std) * jax.random.normal(rng, mean.shape)
    log_prob = ppo.gaussian_log_prob(action, mean, log_std)
    if student_acts is not None:
      student = self.student_net.policy_mean(learner.student, nobs["state"])
      action = jnp.where(student_acts, student, action)
    value = self.net.value(learner.params, self.critic_input(nobs))
    return action, log_prob, mean, value

  def _rollout(self, state: TrainState, student_acts=None):
    """num_steps env steps for all seeds. Returns the learner (rng advanced), the env
    state, the trajectory (leaves [S, T, N, ...]) and the last observation [S, N]."""
    learner = state.learner
    rngs = jax.vmap(lambda k: jax.random.split(k, self.config.num_steps + 1))(learner.rng)
    learner = learner.replace(rng=rngs[:, 0])
    step_keys = jnp.swapaxes(rngs[:, 1:], 0, 1)  # [T, S, 2]
    want_next_priv = (self.method is not None and self.method.name == "pvp"
                      and self.method.next_step_privileged)

    def step(env_state, key):
      obs = self._seed_view(env_state.obs)
      action, log_prob, mean, value = jax.vmap(
          functools.partial(self._act, student_acts=student_acts))(learner, obs, key)
      next_state = self.wrapped_env.step(
          env_state, action.reshape((self.num_seeds * self.num_envs,) + action.shape[2:]))
      final_obs = self._seed_view(next_state.info["final_obs"])
      final_value = jax.vmap(lambda l, o: self.net.value(
          l.params, self.critic_input(self.normalize(l.obs_norm, o))))(learner, final_obs)
      episode = next_state.info["episode_metrics"]
      record = dict(
          obs=obs, action=action, log_prob=log_prob, mean=mean, value=value,
          reward=self._seed_view(next_state.reward), done=self._seed_view(next_state.done),
          truncation=self._seed_view(next_state.info["truncation"]),
          final_value=final_value,
          episode_return=self._seed_view(episode["sum_reward"]),
          episode_length=self._seed_view(episode["length"]),
          env_metrics=self._seed_view(next_state.metrics))
      if want_next_priv:
        record["next_obs"] = final_obs
      return next_state, record

    env_state, traj = jax.lax.scan(step, state.env_state, step_keys,
                                   unroll=int(self.config.rollout_unroll))
    traj = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), traj)  # [S, T, N, ...]
    traj = self._constrain_envs(traj, axis=2)
    return learner, env_state, traj, self._seed_view(env_state.obs)

  def _rollout_metrics(self, traj) -> dict:
    done = traj["done"]
    count = done.sum(axis=(1, 2))
    mean_at_done = lambda x: jnp.where(  # noqa: E731
        count > 0, (x * done).sum(axis=(1, 2)) / jnp.maximum(count, 1), jnp.nan)
    metrics = {"episode/return": mean_at_done(traj["episode_return"]),
               "episode/length": mean_at_done(traj["episode_length"]),
               "episode/count": count,
               "reward/raw_mean": traj["reward"].mean(axis=(1, 2))}
    for key, value in traj["env_metrics"].items():
      metrics[f"env/{key}"] = value.mean(axis=(1, 2))
    return metrics
