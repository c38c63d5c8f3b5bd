"""Actor-critic networks of the paper's architecture table (Flax linen).

Policy: encoder obs->512-ELU-256-ELU-128 (no output activation, SRL attaches here),
head 128->128-ELU->A, Gaussian with a learnable state-independent log-std.
Value: encoder of the same shape on the critic input, head 128->128-ELU->1. The paper
table lists Linear(256, 128) as the first value-head layer, which cannot follow a 128-d
encoder; like the reference code we use 128.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

Params = Any


def aligned_dot_general(align: int):
  """`nn.Dense(dot_general=...)` whose contracting dimension is zero-padded to a
  multiple of `align` in both operands (None, flax's plain matmul, for align 1): the
  same product, but GPU GEMM kernels get 16-byte-aligned rows (an odd-sized input ran its
  first-layer GEMMs with cuBLAS's slow `align1` kernels). The kernel
  parameter keeps its shape."""
  if align <= 1:
    return None

  def dot_general(lhs, rhs, dimension_numbers, precision=None, **kwargs):
    (lhs_contract, rhs_contract), _ = dimension_numbers
    size = lhs.shape[lhs_contract[0]]
    pad = -size % align
    if pad and len(lhs_contract) == 1:
      def padded(x, axis):
        widths = [(0, 0)] * x.ndim
        widths[axis] = (0, pad)
        return jnp.pad(x, widths)
      lhs, rhs = padded(lhs, lhs_contract[0]), padded(rhs, rhs_contract[0])
    return jax.lax.dot_general(lhs, rhs, dimension_numbers, precision=precision, **kwargs)
  return dot_general


def _take(a: jax.Array, cols: Sequence[int], axis: int) -> jax.Array:
  """a's entries `cols` on `axis`; a slice when they are contiguous (no gather, and the
  gradient is a pad instead of a scatter)."""
  lo = cols[0]
  if tuple(cols) == tuple(range(lo, lo + len(cols))):
    return jax.lax.slice_in_dim(a, lo, lo + len(cols), axis=axis)
  return jnp.take(a, np.asarray(cols), axis=axis)


class MLP(nn.Module):
  """Dense layers with ELU between them (and after the last if `activate_final`).

  With `views` (slot views of x's first rows: objects with `rows`, `cols` and `values`,
  e.g. srl.SlotView; their x is this x) it returns (z, [z_view, ...]). A view differs
  from those rows of x only in columns cols, so its first-layer pre-activation is theirs
  plus (values - x[:rows, cols]) @ W[cols]: the [B, D] x [D, H] product and its weight
  gradient are computed once for x and all views; the later layers run per view."""

  features: Sequence[int]
  activate_final: bool = False
  dtype: Any = jnp.float32      # compute dtype; params are float32 either way
  matmul_align: int = 1         # see aligned_dot_general; 1 = plain matmuls

  @nn.compact
  def __call__(self, x, views=None):
    dot_general = aligned_dot_general(self.matmul_align)
    hs = [x]
    for i, size in enumerate(self.features):
      dense = nn.Dense(size, dtype=self.dtype, dot_general=dot_general, name=f"dense_{i}")
      hs = [dense(h) for h in hs]
      if i == 0 and views:
        kernel = dense.variables["params"]["kernel"]
        hs += [hs[0][:v.rows] + self._slot_delta(x[:v.rows], kernel, v, dot_general)
               for v in views]
      if i < len(self.features) - 1 or self.activate_final:
        hs = [nn.elu(h) for h in hs]
    zs = [h.astype(jnp.float32) for h in hs]
    return zs[0] if views is None else (zs[0], zs[1:])

  def _slot_delta(self, x, kernel, view, dot_general):
    """(values - x[..., cols]) @ kernel[cols] in the compute dtype."""
    diff = (view.values - _take(x, view.cols, -1)).astype(self.dtype)
    rows = _take(kernel, view.cols, 0).astype(self.dtype)
    return (dot_general or jax.lax.dot_general)(diff, rows, (((diff.ndim - 1,), (0,)), ((), ())))


@dataclasses.dataclass(frozen=True)
class ActorCritic:
  """The four MLPs of the agent and pure functions over their params dict.

  params = {'policy_encoder', 'policy_head', 'value_encoder', 'value_head', 'log_std'}.
  """

  actor_dim: int
  critic_dim: int
  action_dim: int
  policy_encoder_sizes: tuple[int, ...] = (512, 256, 128)
  policy_head_sizes: tuple[int, ...] = (128,)
  value_encoder_sizes: tuple[int, ...] = (512, 256, 128)
  value_head_sizes: tuple[int, ...] = (128,)
  init_std: float = 1.0
  compute_dtype: str = "float32"
  matmul_align: int = 1

  @property
  def modules(self) -> dict[str, MLP]:
    kw = dict(dtype=jnp.dtype(self.compute_dtype), matmul_align=self.matmul_align)
    return {
        "policy_encoder": MLP(self.policy_encoder_sizes, **kw),
        # ELU after the encoder output is not in the table: the head starts linear.
        "policy_head": MLP(tuple(self.policy_head_sizes) + (self.action_dim,), **kw),
        "value_encoder": MLP(self.value_encoder_sizes, **kw),
        "value_head": MLP(tuple(self.value_head_sizes) + (1,), **kw),
    }

  @property
  def policy_feature_dim(self) -> int:
    return self.policy_encoder_sizes[-1]

  @property
  def value_feature_dim(self) -> int:
    return self.value_encoder_sizes[-1]

  def init(self, rng: jax.Array) -> Params:
    keys = jax.random.split(rng, 4)
    m = self.modules
    return {
        "policy_encoder": m["policy_encoder"].init(keys[0], jnp.zeros((1, self.actor_dim))),
        "policy_head": m["policy_head"].init(keys[1], jnp.zeros((1, self.policy_feature_dim))),
        "value_encoder": m["value_encoder"].init(keys[2], jnp.zeros((1, self.critic_dim))),
        "value_head": m["value_head"].init(keys[3], jnp.zeros((1, self.value_feature_dim))),
        "log_std": jnp.full((self.action_dim,), math.log(self.init_std), jnp.float32),
    }

  def encode(self, name: str, encoder_params: Params, x: jax.Array) -> jax.Array:
    """Features of encoder `name` ('policy_encoder' | 'value_encoder')."""
    return self.modules[name].apply(encoder_params, x)

  def encode_with_views(self, name: str, encoder_params: Params, x: jax.Array,
                        views: Sequence[Any]) -> tuple[jax.Array, list[jax.Array]]:
    """(features of x, [features of each view]) for slot views of x (srl.SlotView) in
    one pass that shares x's first-layer product with the views (see MLP)."""
    return self.modules[name].apply(encoder_params, x, tuple(views))

  def policy_head(self, params: Params, z: jax.Array) -> jax.Array:
    """Action mean from policy-encoder features (the PPO loss shares them with SRL)."""
    return self.modules["policy_head"].apply(params["policy_head"], z)

  def value_head(self, params: Params, z: jax.Array) -> jax.Array:
    return self.modules["value_head"].apply(params["value_head"], z)[..., 0]

  def policy_mean(self, params: Params, actor_obs: jax.Array) -> jax.Array:
    return self.policy_head(params, self.encode("policy_encoder", params["policy_encoder"],
                                                actor_obs))

  def value(self, params: Params, critic_obs: jax.Array) -> jax.Array:
    return self.value_head(params, self.encode("value_encoder", params["value_encoder"],
                                               critic_obs))


def make_actor_critic(network_config, actor_dim: int, critic_dim: int,
                      action_dim: int) -> ActorCritic:
  return ActorCritic(
      actor_dim=actor_dim, critic_dim=critic_dim, action_dim=action_dim,
      policy_encoder_sizes=tuple(network_config.policy_encoder),
      policy_head_sizes=tuple(network_config.policy_head),
      value_encoder_sizes=tuple(network_config.value_encoder),
      value_head_sizes=tuple(network_config.value_head),
      init_std=float(network_config.init_std),
      compute_dtype=str(network_config.compute_dtype),
      matmul_align=int(network_config.matmul_align))
