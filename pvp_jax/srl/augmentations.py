"""Observation augmentations of SimSiam and SPR (applied to the encoder input, i.e.
after observation normalisation when that is on).

Each is `fn(rng, x[B, D]) -> x'`; parameters come from config `srl.augment`.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

from pvp_jax.config import AUGMENT_KEYS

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


_BUILDERS = {"random_masking": random_masking, "gaussian_noise": gaussian_noise,
             "random_amplitude_scaling": random_amplitude_scaling, "identity": identity}


def make_augmentation(name: str, augment_config) -> Augmentation:
  """The augmentation `name`, built from the srl.augment settings it reads
  (`config.AUGMENT_KEYS`, which also tells a sweep which settings a method ignores)."""
  if name not in AUGMENT_KEYS:
    raise ValueError(f"unknown augmentation {name!r}; allowed: {', '.join(AUGMENT_KEYS)}")
  return _BUILDERS[name](*(float(augment_config[k]) for k in AUGMENT_KEYS[name]))
