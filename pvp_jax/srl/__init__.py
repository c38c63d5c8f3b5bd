"""State representation learning methods behind one interface.

Every method is an `SRLMethod`:
  state = method.init(rng, dims, encoder_params)              -> SRLState(params, extra)
  loss, (extra, aux) = method.loss(params, extra, encode, encoder_params, batch, rng)
  extra = method.post_update(extra, params, encoder_params)  (after each applied step)
`params` are trained by gradient together with the encoder; `extra` is state that is
not (BatchNorm statistics, EMA targets). `encode(encoder_params, x) -> z` is the
target encoder (policy or value) whose parameters the SRL gradient also moves; x is an
array or a `SlotView`. The batch holds the samples the SRL loss sees: with data
proportion p < 1 a random p of the minibatch (see training), so its cost scales with p.

Batch keys a method reads (the trainer builds only what `method.batch_keys` names; a
key whose value is the encoder's PPO input holds that very array, a PvP view that differs
from it only in the privileged slot is a `SlotView` of it, and `encode` of either with
`encoder_params` returns features the PPO forward computed, so no pass is repeated):
  'x'            encoder input as the agent sees it in rollouts        [B, D]
  'view_full'    PvP view s = [o ; privileged part]       [B, D] or SlotView
  'view_masked'  PvP view s~ = [o ; 0]                    [B, D] or SlotView
  'seq_x', 'seq_action', 'seq_valid'  SPR windows [B, K+1, D], [B, K, A], [B]

The trainer adds the loss as  L_RL + 1(T) * coef * L_SRL.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from pvp_jax.config import SRL_METHODS, ConfigError


@struct.dataclass
class SlotView:
  """The first len(values) rows of `x` with their columns `cols` replaced by `values`
  [rows, len(cols)], unmaterialised: an encoder can then get the view's first-layer
  product from x's (see networks.MLP), and the trainer can tell the view by identity."""
  x: jax.Array
  values: jax.Array
  cols: tuple[int, ...] = struct.field(pytree_node=False)

  @property
  def rows(self) -> int:
    return self.values.shape[0]

  def materialize(self) -> jax.Array:
    x = self.x[:self.rows]
    return x.at[..., np.asarray(self.cols)].set(self.values.astype(x.dtype))


EncodeFn = Callable[[Any, jax.Array | SlotView], jax.Array]


@struct.dataclass
class SRLState:
  params: Any
  extra: Any


@dataclasses.dataclass(frozen=True)
class SRLDims:
  input_dim: int    # encoder input size
  feature_dim: int  # encoder output size
  action_dim: int


class SRLMethod:
  """Base of all methods; subclasses override init and loss (and post_update)."""

  name: str = ""
  batch_keys: tuple[str, ...] = ("x",)
  sequence_horizon: int = 0  # K > 0: the trainer builds windows of K + 1 steps

  def init(self, rng: jax.Array, dims: SRLDims, encoder_params: Any) -> SRLState:
    raise NotImplementedError

  def loss(self, params, extra, encode: EncodeFn, encoder_params, batch: dict,
           rng: jax.Array) -> tuple[jax.Array, tuple[Any, dict]]:
    raise NotImplementedError

  def post_update(self, extra, params, encoder_params):
    return extra


def masked_mean(values: jax.Array, mask: jax.Array) -> jax.Array:
  mask = mask.astype(values.dtype)
  return jnp.sum(values * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def make_method(srl_config, matmul_align: int = 1,
                compute_dtype: str = "float32") -> SRLMethod | None:
  """The method named by `srl_config.method` ('none' -> None), one of config.SRL_METHODS
  (the one list of method names); `matmul_align` and `compute_dtype` as the networks'
  (`network.matmul_align`, `network.compute_dtype`), so the SRL layers compute like the
  encoders they train."""
  from pvp_jax.srl import pvp, simsiam, spr, vae  # noqa: PLC0415 (avoid import cycle)
  builders = {
      "pvp": lambda c: pvp.PvP(c.pvp, compute_dtype),
      "simsiam": lambda c: simsiam.SimSiam(c.simsiam, c.augment, compute_dtype),
      "spr": lambda c: spr.SPR(c.spr, c.augment, matmul_align, compute_dtype),
      "vae": lambda c: vae.VAE(c.vae, compute_dtype),
  }
  if srl_config.method not in SRL_METHODS:
    raise ConfigError(f"config key 'srl.method' got {srl_config.method!r}; allowed: one of "
                      f"{list(SRL_METHODS)}")
  if srl_config.method == "none":
    return None
  return builders[srl_config.method](srl_config)
