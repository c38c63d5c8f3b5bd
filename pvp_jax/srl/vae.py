"""VAE on the policy (or value) encoder: mu / log-var heads F->latent, decoder
latent->256-ReLU->256-ReLU->input dim, reconstructing the encoder's input observation
(the reference code reconstructs the encoder features, a collapse risk; the paper's
loss reconstructs the observation). Loss = MSE (mean over input dims) + beta * KL
(closed form, mean over latent dims), both per sample, so lambda and beta do not scale
with observation size."""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from pvp_jax.srl import SRLDims, SRLMethod, SRLState


def gaussian_kl_to_standard(mu: jax.Array, logvar: jax.Array) -> jax.Array:
  """KL(N(mu, exp(logvar)) || N(0, I)) summed over the last axis (closed form)."""
  return 0.5 * jnp.sum(mu ** 2 + jnp.exp(logvar) - 1.0 - logvar, axis=-1)


class VAEHeads(nn.Module):
  """`dtype` is the compute dtype (`network.compute_dtype`); params are float32, the
  heads' and the decoder's outputs float32."""
  latent_dim: int
  decoder_hidden: tuple[int, ...]
  out_dim: int
  dtype: Any = jnp.float32

  def setup(self):
    dense = lambda size: nn.Dense(size, dtype=self.dtype)  # noqa: E731
    self.mu = dense(self.latent_dim)
    self.logvar = dense(self.latent_dim)
    self.decoder = [dense(h) for h in self.decoder_hidden] + [dense(self.out_dim)]

  def encode(self, features):
    return self.mu(features).astype(jnp.float32), self.logvar(features).astype(jnp.float32)

  def decode(self, z):
    for layer in self.decoder[:-1]:
      z = nn.relu(layer(z))
    return self.decoder[-1](z).astype(jnp.float32)

  def __call__(self, features, eps):
    mu, logvar = self.encode(features)
    z = mu + jnp.exp(0.5 * logvar) * eps
    return self.decode(z), mu, logvar


class VAE(SRLMethod):
  name = "vae"
  batch_keys = ("x",)

  def __init__(self, config, compute_dtype: str = "float32"):
    self.dtype = jnp.dtype(compute_dtype)
    self.latent_dim = int(config.latent_dim)
    self.decoder_hidden = tuple(int(h) for h in config.decoder_hidden)
    self.beta = float(config.beta)

  def _module(self, out_dim):
    return VAEHeads(self.latent_dim, self.decoder_hidden, out_dim, self.dtype)

  def init(self, rng, dims: SRLDims, encoder_params) -> SRLState:
    module = self._module(dims.input_dim)
    params = module.init(rng, jnp.zeros((1, dims.feature_dim)), jnp.zeros((1, self.latent_dim)))
    return SRLState(params=params, extra={})

  def loss(self, params, extra, encode, encoder_params, batch, rng):
    x = batch["x"]
    features = encode(encoder_params, x)
    eps = jax.random.normal(rng, features.shape[:-1] + (self.latent_dim,))
    recon, mu, logvar = self._module(x.shape[-1]).apply(params, features, eps)
    recon_loss = jnp.mean((recon - jax.lax.stop_gradient(x)) ** 2, axis=-1)
    kl = gaussian_kl_to_standard(mu, logvar) / self.latent_dim
    loss = jnp.mean(recon_loss + self.beta * kl)
    return loss, (extra, {"recon": recon_loss.mean(), "kl": kl.mean()})
