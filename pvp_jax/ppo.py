"""PPO pieces (rsl_rl conventions): Gaussian policy, clipped losses, KL-adaptive
learning rate, running return-variance reward scaling, the optimiser."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from brax.training.acme import running_statistics

LOG_2PI = float(jnp.log(2.0 * jnp.pi))


def gaussian_log_prob(x: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
  z = (x - mean) * jnp.exp(-log_std)
  return jnp.sum(-0.5 * z * z - log_std - 0.5 * LOG_2PI, axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
  return jnp.sum(log_std + 0.5 * (1.0 + LOG_2PI), axis=-1)


def gaussian_kl(mean_old, log_std_old, mean_new, log_std_new) -> jax.Array:
  """KL(old || new) of diagonal Gaussians, summed over action dims."""
  var_old = jnp.exp(2.0 * log_std_old)
  var_new = jnp.exp(2.0 * log_std_new)
  return jnp.sum(log_std_new - log_std_old + (var_old + (mean_old - mean_new) ** 2)
                 / (2.0 * var_new) - 0.5, axis=-1)


class PPOBatch(NamedTuple):
  """One minibatch of rollout samples (leading axis B)."""
  actor_obs: jax.Array
  critic_obs: jax.Array
  action: jax.Array
  log_prob: jax.Array    # behaviour log-prob
  mean: jax.Array        # behaviour mean (for the KL of the lr schedule)
  log_std: jax.Array     # behaviour log-std, [B, A]
  value: jax.Array       # behaviour value (for value clipping)
  advantage: jax.Array
  target: jax.Array      # value target (GAE return)


def ppo_losses(mean: jax.Array, log_std: jax.Array, value: jax.Array, batch: PPOBatch,
               clip_eps: float, value_clip: float) -> dict[str, jax.Array]:
  """Clipped surrogate, (clipped) value loss, entropy and KL for one minibatch."""
  log_prob = gaussian_log_prob(batch.action, mean, log_std)
  ratio = jnp.exp(log_prob - batch.log_prob)
  surrogate = -batch.advantage * ratio
  surrogate_clipped = -batch.advantage * jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
  policy_loss = jnp.mean(jnp.maximum(surrogate, surrogate_clipped))
  if value_clip > 0:
    value_clipped = batch.value + jnp.clip(value - batch.value, -value_clip, value_clip)
    value_loss = jnp.mean(jnp.maximum((value - batch.target) ** 2,
                                      (value_clipped - batch.target) ** 2))
  else:
    value_loss = jnp.mean((value - batch.target) ** 2)
  entropy = jnp.mean(gaussian_entropy(jnp.broadcast_to(log_std, mean.shape)))
  kl = jnp.mean(gaussian_kl(batch.mean, batch.log_std, jax.lax.stop_gradient(mean),
                            jax.lax.stop_gradient(jnp.broadcast_to(log_std, mean.shape))))
  clip_fraction = jnp.mean((jnp.abs(ratio - 1.0) > clip_eps).astype(jnp.float32))
  return dict(policy_loss=policy_loss, value_loss=value_loss, entropy=entropy, kl=kl,
              clip_fraction=clip_fraction)


def ppo_total_loss(losses: dict[str, jax.Array], value_coef: float,
                   entropy_coef: float) -> jax.Array:
  return (losses["policy_loss"] + value_coef * losses["value_loss"]
          - entropy_coef * losses["entropy"])


def adaptive_lr(lr: jax.Array, kl: jax.Array, desired_kl: float, factor: float,
                lr_min: float, lr_max: float) -> jax.Array:
  """rsl_rl's rule: KL > 2 kl* -> lr / factor (floor lr_min); KL < kl*/2 -> lr * factor
  (cap lr_max). A non-finite KL leaves lr as it is."""
  lr_down = jnp.maximum(lr / factor, lr_min)
  lr_up = jnp.minimum(lr * factor, lr_max)
  new = jnp.where(kl > 2.0 * desired_kl, lr_down, jnp.where(kl < 0.5 * desired_kl, lr_up, lr))
  return jnp.where(jnp.isfinite(kl), new, lr)


def make_optimizer(learning_rate: float, max_grad_norm: float | None):
  """Adam (optionally after global-norm clipping) with the lr as an injected
  hyperparameter, so the adaptive schedule can set it inside the jit. Per leaf: one flat
  vector (`optax.flatten`) was slower on the CPU."""
  def build(learning_rate):
    adam = optax.adam(learning_rate)
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), adam) if max_grad_norm else adam
  return optax.inject_hyperparams(build)(learning_rate=learning_rate)


def with_lr(opt_state: Any, lr: jax.Array) -> Any:
  """The optimiser state with its injected learning rate replaced."""
  hyper = dict(opt_state.hyperparams)
  hyper["learning_rate"] = jnp.asarray(lr, dtype=jnp.asarray(hyper["learning_rate"]).dtype)
  return opt_state._replace(hyperparams=hyper)


# --- reward normalisation: scale rewards by the running std of the discounted return ---

class RewardNormState(NamedTuple):
  returns: jax.Array  # [N] running discounted return of each env
  stats: running_statistics.RunningStatisticsState  # of the scalar return


def running_statistics_init(nest) -> running_statistics.RunningStatisticsState:
  """brax's running statistics of `nest`, with `std_eps` a float32 array: brax keeps it a
  Python float, which a jitted init returns weakly typed while a checkpoint restores it
  strongly typed, so the training step would compile again on every resume."""
  stats = running_statistics.init_state(nest)
  return stats.replace(std_eps=jnp.asarray(stats.std_eps, jnp.float32))


def reward_norm_init(num_envs: int) -> RewardNormState:
  return RewardNormState(jnp.zeros((num_envs,), jnp.float32),
                         running_statistics_init(jnp.zeros(())))


def normalize_rewards(state: RewardNormState, rewards: jax.Array, dones: jax.Array,
                      gamma: float) -> tuple[RewardNormState, jax.Array]:
  """rewards, dones: [T, N]. Updates the return statistics with this rollout's returns
  (gym's NormalizeReward, batched per rollout) and divides rewards by their std."""
  def accumulate(ret, x):
    r, d = x
    ret = ret * gamma + r
    return ret * (1.0 - d), ret

  returns, seen = jax.lax.scan(accumulate, state.returns, (rewards, dones))
  stats = running_statistics.update(state.stats, seen.reshape(-1), std_min_value=1e-2)
  return RewardNormState(returns, stats), rewards / stats.std
