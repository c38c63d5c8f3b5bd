"""SimSiam (Chen & He 2021) on observations: two augmented views, a shared predictor
128->512 (no bias)->BatchNorm->ReLU->512->128, symmetric negative cosine with
stop-gradient. PvP reuses the predictor and the loss with other views."""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from pvp_jax.srl import SRLDims, SRLMethod, SRLState, masked_mean
from pvp_jax.srl.augmentations import make_augmentation


# Parameter and statistics names are those flax's Dense / vmapped BatchNorm / Dense
# modules gave them, so checkpoints written before the fold restore.
_IN, _OUT, _BN = "Dense_0", "Dense_1", ("Vmap_BatchNorm_0", "BatchNorm_0")
_BN_MOMENTUM, _BN_EPS = 0.9, 1e-5


def init_predictor(rng, hidden: int, feature_dim: int, num_views: int = 2) -> SRLState:
  """Predictor params (flax Dense's initialisers) and per-view BatchNorm statistics."""
  k_in, k_out = jax.random.split(rng)
  lecun = nn.initializers.lecun_normal()
  params = {_IN: {"kernel": lecun(k_in, (feature_dim, hidden))},
            _BN[0]: {_BN[1]: {"scale": jnp.ones(hidden), "bias": jnp.zeros(hidden)}},
            _OUT: {"kernel": lecun(k_out, (hidden, feature_dim)),
                   "bias": jnp.zeros(feature_dim)}}
  stats = {"mean": jnp.zeros((num_views, hidden)), "var": jnp.ones((num_views, hidden))}
  return SRLState(params=params, extra={"batch_stats": {_BN[0]: {_BN[1]: stats}}})


def predict(params, extra, z: jax.Array, mask: jax.Array | None = None):
  """Linear (no bias) -> train-mode BatchNorm -> ReLU -> Linear on views stacked on
  axis 0, z [V, B, D] -> (p [V, B, D], new extra); each view is normalised with its own
  statistics over its kept samples, all parameters are shared.

  The BatchNorm is folded into the first layer: h = z W has batch mean m W and per-unit
  variance diag(W^T C W), C the covariance of z, so the normalised layer is
  (z - m) @ (W * s) + beta with s = gamma / sqrt(var + eps). The statistics then come
  from a [D, D] matrix instead of passes over the [V, B, hidden] layer, and the layer
  is written once (same function, gradients included, as flax's BatchNorm)."""
  kernel = params[_IN]["kernel"]
  bn = params[_BN[0]][_BN[1]]
  weights = (jnp.ones(z.shape[1]) if mask is None else mask.astype(z.dtype))
  weights = weights / jnp.maximum(jnp.sum(weights), 1.0)
  mean_z = jnp.einsum("b,vbd->vd", weights, z)
  centred = z - mean_z[:, None]
  cov = jnp.einsum("vbd,vbe->vde", centred * weights[:, None], centred)
  mean = mean_z @ kernel                                                  # [V, hidden]
  var = jnp.maximum(jnp.einsum("vde,dh,eh->vh", cov, kernel, kernel), 0.0)
  scale = bn["scale"] * jax.lax.rsqrt(var + _BN_EPS)
  hidden = nn.relu(jnp.einsum("vbd,vdh->vbh", centred, kernel * scale[:, None]) + bn["bias"])
  p = hidden @ params[_OUT]["kernel"] + params[_OUT]["bias"]
  stats = extra["batch_stats"][_BN[0]][_BN[1]]
  new_stats = jax.tree.map(lambda old, new: _BN_MOMENTUM * old + (1 - _BN_MOMENTUM)
                           * jax.lax.stop_gradient(new), stats, {"mean": mean, "var": var})
  return p, {"batch_stats": {_BN[0]: {_BN[1]: new_stats}}}


def negative_cosine(p: jax.Array, z: jax.Array) -> jax.Array:
  """D(p, z) = -cos(p, z) per sample; z is detached (stop-gradient)."""
  z = jax.lax.stop_gradient(z)
  p = p / jnp.maximum(jnp.linalg.norm(p, axis=-1, keepdims=True), 1e-8)
  z = z / jnp.maximum(jnp.linalg.norm(z, axis=-1, keepdims=True), 1e-8)
  return -jnp.sum(p * z, axis=-1)


def siamese_loss(scale: float, params, extra, z1, z2, mask):
  """scale * [D(p1, sg(z2)) + D(p2, sg(z1))] averaged over kept samples."""
  z = jnp.stack([z1, z2])
  p, extra = predict(params, extra, z, mask)
  per_sample = negative_cosine(p, z[::-1]).sum(axis=0)
  loss = scale * masked_mean(per_sample, mask)
  cos = -0.5 * masked_mean(per_sample, mask)
  return loss, (extra, {"cosine": cos})


class SimSiam(SRLMethod):
  name = "simsiam"
  batch_keys = ("x",)

  def __init__(self, config, augment_config):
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
    return siamese_loss(self.scale, params, extra, z1, z2, mask)
