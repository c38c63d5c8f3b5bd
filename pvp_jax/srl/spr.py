"""SPR (Schwarzer et al. 2021): K-step latent rollout conditioned on actions, matched to
an EMA target encoder + projector under stop-gradient.

z_0 = f(aug(o_t)), z_{k} = T([z_{k-1}; a_{t+k-1}]) with T = Linear(F+A, 512)-ReLU-
Linear(512, F); y_k = q(g(z_k)) with projector g: F->256 and predictor q: 256->256-ReLU->256;
target t_k = g'(f'(aug(o_{t+k}))), (f', g') an EMA of (f, g) with rate tau. The online
branch computes q(g(z)) with the linear g folded into q's first layer (`project_predict`).
Loss per window = sum_k || y_k/|y_k| - t_k/|t_k| ||^2 (mean over k with
`average_over_horizon`); windows that cross an episode end are masked out by the trainer
(`seq_valid`). The reference code uses tau = 0 (a copy); the paper says EMA: default 0.99.
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from pvp_jax.networks import aligned_dot_general
from pvp_jax.srl import SRLDims, SRLMethod, SRLState, masked_mean
from pvp_jax.srl.augmentations import make_augmentation


# `dtype` below is the compute dtype (`network.compute_dtype`); params are float32 and
# the outputs are returned in float32.

class Transition(nn.Module):
  hidden: int
  out: int
  matmul_align: int = 1   # [z; a] has F + A inputs (159 on Oli): see aligned_dot_general
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, z, a):
    dense = nn.Dense(self.hidden, dtype=self.dtype,
                     dot_general=aligned_dot_general(self.matmul_align))
    h = nn.relu(dense(jnp.concatenate([z, a], axis=-1)))
    return nn.Dense(self.out, dtype=self.dtype)(h).astype(jnp.float32)


class Projector(nn.Module):
  dim: int
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, z):
    return nn.Dense(self.dim, dtype=self.dtype)(z).astype(jnp.float32)


class OnlinePredictor(nn.Module):
  dim: int
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, y):
    h = nn.relu(nn.Dense(self.dim, dtype=self.dtype)(y))
    return nn.Dense(self.dim, dtype=self.dtype)(h).astype(jnp.float32)


def project_predict(predictor: OnlinePredictor, projector_params, predictor_params, z):
  """predictor(Projector(z)) with the linear projector folded into the predictor's first
  layer, (z W_g + b_g) W_1 + b_1 = z (W_g W_1) + (b_g W_1 + b_1): the same function and
  gradients (the fold is differentiated through), without the 256 x 256 GEMM per latent
  in the forward and both backward products (XLA's count: -12% of SPR's FLOPs over PPO).
  The params keep their layout, so the EMA target projector is unchanged."""
  g = projector_params["params"]["Dense_0"]
  first = predictor_params["params"]["Dense_0"]
  product = lambda a, b: jnp.matmul(a, b, precision=jax.lax.Precision.HIGHEST)  # noqa: E731
  folded = {"kernel": product(g["kernel"], first["kernel"]),
            "bias": product(g["bias"], first["kernel"]) + first["bias"]}
  return predictor.apply({"params": {**predictor_params["params"], "Dense_0": folded}}, z)


def _normalize(v):
  return v / jnp.maximum(jnp.linalg.norm(v, axis=-1, keepdims=True), 1e-8)


def window_valid(dones: jax.Array, horizon: int) -> jax.Array:
  """dones [T, N] -> valid [T, N]: a window starting at t holds t..t+K inside the
  rollout and no episode end at steps t..t+K-1 (an end at t+k-1 makes o_{t+k} a reset)."""
  num_steps = dones.shape[0]
  padded = jnp.concatenate([dones, jnp.zeros((horizon,) + dones.shape[1:], dones.dtype)])
  ends = sum(padded[k:k + num_steps] for k in range(horizon))
  inside = jnp.arange(num_steps) + horizon <= num_steps - 1
  return (ends == 0) & inside.reshape((num_steps,) + (1,) * (dones.ndim - 1))


class SPR(SRLMethod):
  name = "spr"
  batch_keys = ("seq_x", "seq_action", "seq_valid")

  def __init__(self, config, augment_config, matmul_align: int = 1,
               compute_dtype: str = "float32"):
    self.matmul_align = int(matmul_align)
    self.dtype = jnp.dtype(compute_dtype)
    self.sequence_horizon = int(config.horizon)
    self.tau = float(config.tau)
    self.hidden = int(config.transition_hidden)
    self.proj_dim = int(config.projector_dim)
    self.average = bool(config.average_over_horizon)
    self.augment = make_augmentation(config.augmentation, augment_config)

  def _modules(self, feature_dim):
    return (Transition(self.hidden, feature_dim, self.matmul_align, self.dtype),
            Projector(self.proj_dim, self.dtype), OnlinePredictor(self.proj_dim, self.dtype))

  def init(self, rng, dims: SRLDims, encoder_params) -> SRLState:
    transition, projector, predictor = self._modules(dims.feature_dim)
    k1, k2, k3 = jax.random.split(rng, 3)
    z = jnp.zeros((1, dims.feature_dim))
    params = {
        "transition": transition.init(k1, z, jnp.zeros((1, dims.action_dim))),
        "projector": projector.init(k2, z),
        "predictor": predictor.init(k3, jnp.zeros((1, self.proj_dim))),
    }
    extra = {"target_encoder": encoder_params, "target_projector": params["projector"]}
    return SRLState(params=params, extra=jax.tree.map(jnp.array, extra))

  def loss(self, params, extra, encode, encoder_params, batch, rng):
    seq_x, seq_a = batch["seq_x"], batch["seq_action"]
    num_samples, horizon = seq_a.shape[:2]
    k_online, k_target = jax.random.split(rng)
    z = encode(encoder_params, self.augment(k_online, seq_x[:, 0]))
    transition, projector, predictor = self._modules(z.shape[-1])
    latents = []
    for k in range(horizon):   # the latent rollout is sequential ...
      z = transition.apply(params["transition"], z, seq_a[:, k])
      latents.append(z)
    # ... the projections and the K target steps are not: one call each over all steps
    # (fewer, larger GPU kernels than one per step).
    y = project_predict(predictor, params["projector"], params["predictor"],
                        jnp.stack(latents, axis=1))
    future = seq_x[:, 1:].reshape((num_samples * horizon, seq_x.shape[-1]))
    target = projector.apply(extra["target_projector"],
                             encode(extra["target_encoder"], self.augment(k_target, future)))
    target = jax.lax.stop_gradient(target).reshape(y.shape)
    per_sample = jnp.sum((_normalize(y) - _normalize(target)) ** 2, axis=-1)   # [B, K]
    per_sample = per_sample.mean(-1) if self.average else per_sample.sum(-1)
    valid = batch["seq_valid"].astype(jnp.float32)
    return masked_mean(per_sample, valid), (extra, {"valid_fraction": valid.mean()})

  def post_update(self, extra, params, encoder_params):
    ema = lambda t, o: self.tau * t + (1.0 - self.tau) * o  # noqa: E731
    return {"target_encoder": jax.tree.map(ema, extra["target_encoder"], encoder_params),
            "target_projector": jax.tree.map(ema, extra["target_projector"],
                                             params["projector"])}
