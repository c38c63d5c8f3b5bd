"""Generalized advantage estimation over time-major rollouts, with time-out bootstrapping.

Convention: arrays are [T, ...]; `dones[t]` is 1 when the episode ended at step t
(termination or time-out), so V(s_{t+1}) of the next rollout entry (already the reset
state) must not be used. Time-outs are bootstrapped rsl_rl-style by adding
gamma * V(s_T) to the reward of the truncated step, where s_T is the true final state
(kept before auto-reset), so the value of a state does not depend on the clock.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def bootstrap_timeouts(rewards: jax.Array, truncations: jax.Array,
                       final_values: jax.Array, gamma: float) -> jax.Array:
  """r_t + gamma * V(s_final) where the episode was cut by a time-out (not a fall)."""
  return rewards + gamma * truncations * final_values


def compute_gae(rewards: jax.Array, values: jax.Array, dones: jax.Array,
                last_value: jax.Array, gamma: float, gae_lambda: float
                ) -> tuple[jax.Array, jax.Array]:
  """Returns (advantages, value targets), both [T, ...].

  delta_t = r_t + gamma (1 - d_t) V_{t+1} - V_t;  A_t = delta_t + gamma lambda (1 - d_t) A_{t+1}
  with V_T = last_value (the value of the state after the last step).
  """
  next_values = jnp.concatenate([values[1:], last_value[None]], axis=0)
  not_done = 1.0 - dones
  deltas = rewards + gamma * not_done * next_values - values

  def backward(acc, x):
    delta, nd = x
    acc = delta + gamma * gae_lambda * nd * acc
    return acc, acc

  _, advantages = jax.lax.scan(backward, jnp.zeros_like(last_value), (deltas, not_done),
                               reverse=True)
  return advantages, advantages + values
