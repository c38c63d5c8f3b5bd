"""Observation augmentations of SimSiam and SPR (applied to the encoder input, i.e.
after observation normalisation when that is on).

Each is `fn(rng, x[B, D]) -> x'`; parameters come from config `srl.augment`. Their random
bits come from the PRNG `srl.augment.prng`: JAX's default Threefry, or 'rbg' (XLA's
RngBitGenerator, Philox on GPUs), which draws the same distributions from fewer integer
operations. SPR draws 6 x 520 noise values per sample and minibatch step on Oli.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

from pvp_jax.config import AUGMENT_PRNGS

Augmentation = Callable[[jax.Array, jax.Array], jax.Array]


def random_masking(mask_prob: float) -> Augmentation:
  """Zeroes each element independently with probability `mask_prob`."""
  def apply(rng, x):
    keep = jax.random.bernoulli(rng, 1.0 - mask_prob, x.shape)
    return jnp.where(keep, x, 0.0)
  return apply


def gaussian_noise(std: float) -> Augmentation:
  def apply(rng, x):
    return x + std * jax.random.normal(rng, x.shape, x.dtype)
  return apply


def random_amplitude_scaling(low: float, high: float) -> Augmentation:
  """One factor U(low, high) per sample, shared by all its elements."""
  def apply(rng, x):
    scale = jax.random.uniform(rng, x.shape[:-1] + (1,), x.dtype, low, high)
    return x * scale
  return apply


def identity() -> Augmentation:
  return lambda rng, x: x


def _with_prng(augmentation: Augmentation, prng: str) -> Augmentation:
  """`augmentation` drawing from a key of `prng` derived from the (Threefry) rng."""
  if prng == "threefry":
    return augmentation
  if prng not in AUGMENT_PRNGS:
    raise ValueError(f"config key 'srl.augment.prng' got {prng!r}; allowed: "
                     f"{list(AUGMENT_PRNGS)}")
  def apply(rng, x):
    key = jax.random.wrap_key_data(jax.random.bits(rng, (4,), jnp.uint32), impl=prng)
    return augmentation(key, x)
  return apply


def make_augmentation(name: str, augment_config) -> Augmentation:
  if name == "random_masking":
    augmentation = random_masking(float(augment_config.mask_prob))
  elif name == "gaussian_noise":
    augmentation = gaussian_noise(float(augment_config.noise_std))
  elif name == "random_amplitude_scaling":
    augmentation = random_amplitude_scaling(float(augment_config.scale_low),
                                            float(augment_config.scale_high))
  elif name == "identity":
    return identity()
  else:
    raise ValueError(f"unknown augmentation {name!r}; allowed: random_masking, "
                     "gaussian_noise, random_amplitude_scaling, identity")
  return _with_prng(augmentation, augment_config.prng)
