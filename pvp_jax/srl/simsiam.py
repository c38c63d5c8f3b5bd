"""SimSiam (Chen & He 2021) on observations: two augmented views, a shared predictor
128->512 (no bias)->BatchNorm->ReLU->512->128, symmetric negative cosine with
stop-gradient. PvP reuses the predictor and the loss with other views."""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from pvp_jax.srl import SRLDims, SRLMethod, SRLState
from pvp_jax.srl.augmentations import make_augmentation


class _BatchNorm(nn.Module):
  """Train-mode BatchNorm over the batch (flax computes the statistics in float32 for
  any dtype). A module of its own so that the parameters keep the path of saved runs
  (Vmap_BatchNorm_0/BatchNorm_0), which nn.vmap of nn.BatchNorm itself would rename."""
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, h):
    return nn.BatchNorm(use_running_average=False, momentum=0.9, dtype=self.dtype)(h)


class SiamesePredictor(nn.Module):
  """One predictor applied to views stacked on axis 0, z [V, B, D] -> p [V, B, out]:
  one matmul per layer for all views (fewer GPU kernels), BatchNorm statistics per view
  as with one call per view, all parameters shared. `dtype` is the compute dtype (the
  networks' `network.compute_dtype`); params are float32 and p is returned in float32."""
  hidden: int
  out: int
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, z):
    h = nn.Dense(self.hidden, use_bias=False, dtype=self.dtype)(z)
    per_view = nn.vmap(_BatchNorm, variable_axes={"params": None, "batch_stats": 0},
                       split_rngs={"params": False})
    p = nn.Dense(self.out, dtype=self.dtype)(nn.relu(per_view(self.dtype)(h)))
    return p.astype(jnp.float32)


def negative_cosine(p: jax.Array, z: jax.Array) -> jax.Array:
  """D(p, z) = -cos(p, z) per sample; z is detached (stop-gradient)."""
  z = jax.lax.stop_gradient(z)
  p = p / jnp.maximum(jnp.linalg.norm(p, axis=-1, keepdims=True), 1e-8)
  z = z / jnp.maximum(jnp.linalg.norm(z, axis=-1, keepdims=True), 1e-8)
  return -jnp.sum(p * z, axis=-1)


def init_predictor(rng, hidden: int, feature_dim: int) -> SRLState:
  module = SiamesePredictor(hidden, feature_dim)
  variables = module.init(rng, jnp.zeros((2, 2, feature_dim)))
  return SRLState(params=variables["params"], extra={"batch_stats": variables["batch_stats"]})


def siamese_loss(hidden: int, scale: float, params, extra, z1, z2, dtype=jnp.float32):
  """scale * [D(p1, sg(z2)) + D(p2, sg(z1))] averaged over the samples."""
  z = jnp.stack([z1, z2])
  module = SiamesePredictor(hidden, z1.shape[-1], dtype)
  p, updates = module.apply({"params": params, **extra}, z, mutable=["batch_stats"])
  mean_negative_cosines = negative_cosine(p, z[::-1]).sum(axis=0).mean()
  loss = scale * mean_negative_cosines
  cos = -0.5 * mean_negative_cosines
  return loss, ({"batch_stats": updates["batch_stats"]}, {"cosine": cos})


class SimSiam(SRLMethod):
  name = "simsiam"
  batch_keys = ("x",)

  def __init__(self, config, augment_config, compute_dtype: str = "float32"):
    self.dtype = jnp.dtype(compute_dtype)
    self.hidden = int(config.predictor_hidden)
    self.scale = float(config.loss_scale)
    self.augment = tuple(make_augmentation(a, augment_config) for a in config.augmentations)

  def init(self, rng, dims: SRLDims, encoder_params) -> SRLState:
    return init_predictor(rng, self.hidden, dims.feature_dim)

  def loss(self, params, extra, encode, encoder_params, batch, rng):
    k1, k2 = jax.random.split(rng)
    x = batch["x"]
    z1 = encode(encoder_params, self.augment[0](k1, x))
    z2 = encode(encoder_params, self.augment[1](k2, x))
    return siamese_loss(self.hidden, self.scale, params, extra, z1, z2, self.dtype)
