"""Epochs x minibatches: the shuffling of a rollout's samples and the reduction of the
minibatch statistics."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def epochs(learner, minibatch_fn, batch_size: int, num_epochs: int, num_minibatches: int):
  """lax.scan over epochs x minibatches of a fresh permutation per epoch.
  minibatch_fn(learner, idx[B], key) -> (learner, stats); returns stats [E, M]."""
  rng, key = jax.random.split(learner.rng)
  learner = learner.replace(rng=rng)
  size = batch_size // num_minibatches

  def epoch(learner, key):
    k_perm, k_mb = jax.random.split(key)
    perm = jax.random.permutation(k_perm, batch_size)[:size * num_minibatches]
    idx = perm.reshape(num_minibatches, size)
    keys = jax.random.split(k_mb, num_minibatches)
    return jax.lax.scan(lambda l, x: minibatch_fn(l, x[0], x[1]), learner, (idx, keys))

  return jax.lax.scan(epoch, learner, jax.random.split(key, num_epochs))


def reduce_stats(stats: dict) -> dict:
  """Minibatch stats [E, M] -> scalars: skips are summed; the rest averaged over the
  minibatches whose update was applied (skipped ones are NaN-ed out)."""
  skipped = stats["learner/nonfinite_skips"] > 0
  out = {"learner/nonfinite_skips": stats["learner/nonfinite_skips"].sum()}
  for key, value in stats.items():
    if key != "learner/nonfinite_skips":
      out[key] = jnp.nanmean(jnp.where(skipped, jnp.nan, value))
  return out
