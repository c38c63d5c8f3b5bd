"""SimSiam (Chen & He 2021) on observations: two augmented views, a shared predictor
128->512 (no bias)->BatchNorm->ReLU->512->128, symmetric negative cosine with
stop-gradient. PvP reuses the predictor and the loss with other views."""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from pvp_jax.srl import SRLDims, SRLMethod, SRLState, masked_mean
from pvp_jax.srl.augmentations import make_augmentation

BN_EPSILON = 1e-5  # flax's and PyTorch's BatchNorm default


def _bn_statistics(h, weight):
  """Per-view mean and inverse std [V, H] of h [V, B, H] over the samples of weight [B]
  (the kept ones), in float32: flax's fast variance E[h^2] - E[h]^2, clipped at 0."""
  hf, w = h.astype(jnp.float32), weight[None, :, None]
  count = jnp.maximum(weight.sum(), 1.0)
  mean = (hf * w).sum(axis=1) / count
  var = jnp.maximum((hf * hf * w).sum(axis=1) / count - mean * mean, 0.0)
  return mean, jax.lax.rsqrt(var + BN_EPSILON), count


@jax.custom_vjp
def batchnorm_relu(h, scale, bias, weight):
  """relu(train-mode BatchNorm(h)) per view: h [V, B, H] in the compute dtype, statistics
  over the samples with weight [B] = 1 (all samples are normalised with them), scale and
  bias [H] shared by the views. Its own VJP keeps every [V, B, H] tensor in h's dtype and
  recomputes the normalised layer from h: autodiff of flax's BatchNorm stored float32
  copies of the layer (bandwidth-bound passes on a GPU)."""
  return _bn_relu_forward(h, scale, bias, weight)[0]


def _bn_relu_forward(h, scale, bias, weight):
  mean, inv_std, count = _bn_statistics(h, weight)
  y = (h.astype(jnp.float32) - mean[:, None]) * (inv_std * scale)[:, None] + bias
  return jnp.maximum(y, 0.0).astype(h.dtype), (h, scale, bias, weight, mean, inv_std, count)


def _bn_relu_backward(residuals, da):
  """d/dh_i = scale * s * [g_i - (w_i / n) (sum_j g_j + xhat_i sum_j g_j xhat_j)] with
  g = da where the output is positive, xhat = (h - mean) s, s the inverse std."""
  h, scale, bias, weight, mean, inv_std, count = residuals
  xhat = (h.astype(jnp.float32) - mean[:, None]) * inv_std[:, None]
  g = jnp.where(xhat * scale + bias > 0.0, da.astype(jnp.float32), 0.0)
  sum_g, sum_gx = g.sum(axis=1), (g * xhat).sum(axis=1)
  k = weight[None, :, None] / count
  dh = (scale * inv_std)[:, None] * (g - k * (sum_g[:, None] + xhat * sum_gx[:, None]))
  return dh.astype(h.dtype), sum_gx.sum(axis=0), sum_g.sum(axis=0), jnp.zeros_like(weight)


batchnorm_relu.defvjp(_bn_relu_forward, _bn_relu_backward)


class _BatchNormReLU(nn.Module):
  """`batchnorm_relu` with its learned scale and bias. No running statistics: the
  predictor runs in train mode only (in training), so they would never be read."""

  @nn.compact
  def __call__(self, h, mask=None):
    scale = self.param("scale", nn.initializers.ones, (h.shape[-1],))
    bias = self.param("bias", nn.initializers.zeros, (h.shape[-1],))
    weight = jnp.ones(h.shape[1]) if mask is None else mask.astype(jnp.float32)
    return batchnorm_relu(h, scale, bias, weight)


class SiamesePredictor(nn.Module):
  """One predictor applied to views stacked on axis 0, z [V, B, D] -> p [V, B, out]:
  one matmul per layer for all views (fewer GPU kernels), BatchNorm statistics per view
  as with one call per view, all parameters shared. `dtype` is the compute dtype (the
  networks' `network.compute_dtype`); params are float32 and p is returned in float32."""
  hidden: int
  out: int
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, z, mask=None):
    h = nn.Dense(self.hidden, use_bias=False, dtype=self.dtype)(z)
    a = _BatchNormReLU(name="BatchNorm_0")(h, mask)
    return nn.Dense(self.out, dtype=self.dtype)(a).astype(jnp.float32)


def negative_cosine(p: jax.Array, z: jax.Array) -> jax.Array:
  """D(p, z) = -cos(p, z) per sample; z is detached (stop-gradient)."""
  z = jax.lax.stop_gradient(z)
  p = p / jnp.maximum(jnp.linalg.norm(p, axis=-1, keepdims=True), 1e-8)
  z = z / jnp.maximum(jnp.linalg.norm(z, axis=-1, keepdims=True), 1e-8)
  return -jnp.sum(p * z, axis=-1)


def init_predictor(rng, hidden: int, feature_dim: int) -> SRLState:
  params = SiamesePredictor(hidden, feature_dim).init(rng, jnp.zeros((2, 2, feature_dim)))
  return SRLState(params=params["params"], extra={})


def siamese_loss(hidden: int, scale: float, params, extra, z1, z2, mask,
                 dtype=jnp.float32):
  """scale * [D(p1, sg(z2)) + D(p2, sg(z1))] averaged over kept samples."""
  z = jnp.stack([z1, z2])
  module = SiamesePredictor(hidden, z1.shape[-1], dtype)
  p = module.apply({"params": params}, z, mask)
  per_sample = negative_cosine(p, z[::-1]).sum(axis=0)
  loss = scale * masked_mean(per_sample, mask)
  cos = -0.5 * masked_mean(per_sample, mask)
  return loss, (extra, {"cosine": cos})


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

  def loss(self, params, extra, encode, encoder_params, batch, rng, mask):
    k1, k2 = jax.random.split(rng)
    x = batch["x"]
    z1 = encode(encoder_params, self.augment[0](k1, x))
    z2 = encode(encoder_params, self.augment[1](k2, x))
    return siamese_loss(self.hidden, self.scale, params, extra, z1, z2, mask, self.dtype)
