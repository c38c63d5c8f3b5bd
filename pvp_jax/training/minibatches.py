"""Epochs x minibatches: the shuffling of a rollout's samples and the reduction of the
minibatch statistics.

The samples of a rollout [T, N] are held as `num_blocks` blocks [D, T * N / D] of
contiguous envs (`to_blocks`), and a minibatch takes B / D samples from each block
(`take`). With one block (ppo.shuffle 'global') a minibatch is a slice of a permutation
of the whole rollout. With a block per device (ppo.shuffle 'device') each device's share
of a minibatch comes from its own envs, so the gather stays on the device instead of
moving samples between shards; only the draw of the minibatches changes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def env_blocks(x: jax.Array, num_blocks: int) -> jax.Array:
  """[T, N, ...] -> [D, T, N / D, ...]: block d holds envs d N/D .. (d+1) N/D - 1 (a
  device's shard of the env axis)."""
  num_steps, num_envs = x.shape[:2]
  x = x.reshape((num_steps, num_blocks, num_envs // num_blocks) + x.shape[2:])
  return jnp.moveaxis(x, 1, 0)


def to_blocks(x: jax.Array, num_blocks: int) -> jax.Array:
  """[T, N, ...] -> [D, T * N / D, ...] (see env_blocks): sample j of block d is step
  j // (N/D) of its env j % (N/D)."""
  x = env_blocks(x, num_blocks)
  return x.reshape(x.shape[:1] + (x.shape[1] * x.shape[2],) + x.shape[3:])


def take(blocks: jax.Array, idx: jax.Array) -> jax.Array:
  """Rows idx [D, b] of each block [D, L, ...] -> [D * b, ...], block-major."""
  rows = jax.vmap(lambda x, i: x[i])(blocks, idx)
  return rows.reshape((-1,) + rows.shape[2:])


def global_indices(idx: jax.Array, num_envs: int) -> jax.Array:
  """Block-local indices [D, b] -> indices t * N + n into the flat rollout [T * N]."""
  num_blocks = idx.shape[0]
  local_envs = num_envs // num_blocks
  t, n = idx // local_envs, idx % local_envs
  n = n + local_envs * jnp.arange(num_blocks)[:, None]
  return (t * num_envs + n).reshape(-1)


def minibatch_indices(key: jax.Array, batch_size: int, num_minibatches: int,
                      num_blocks: int) -> jax.Array:
  """One epoch's minibatches [M, D, B / D] of block-local indices: a fresh permutation
  of each block (of the whole rollout for one block), cut into M pieces."""
  size = batch_size // num_minibatches // num_blocks
  if num_blocks == 1:
    perm = jax.random.permutation(key, batch_size)[None]
  else:
    keys = jax.random.split(key, num_blocks)
    perm = jax.vmap(lambda k: jax.random.permutation(k, batch_size // num_blocks))(keys)
  idx = perm[:, :size * num_minibatches].reshape(num_blocks, num_minibatches, size)
  return jnp.swapaxes(idx, 0, 1)


def epochs(learner, minibatch_fn, batch_size: int, num_epochs: int, num_minibatches: int,
           num_blocks: int = 1):
  """lax.scan over epochs x minibatches of fresh permutations per epoch (see
  minibatch_indices). minibatch_fn(learner, idx [D, B / D], key) -> (learner, stats);
  returns stats [E, M]."""
  rng, key = jax.random.split(learner.rng)
  learner = learner.replace(rng=rng)

  def epoch(learner, key):
    k_perm, k_mb = jax.random.split(key)
    idx = minibatch_indices(k_perm, batch_size, num_minibatches, num_blocks)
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
