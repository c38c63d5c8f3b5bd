"""PvP: SimSiam between the proprio view s~ = [o ; 0] and the privileged view
s = [o ; privileged part] of the same time step (paper Sec. 4.1).

L = scale * [D(p, sg(z~)) + D(p~, sg(z))], z = f(s), z~ = f(s~), p = h(z), p~ = h(z~);
scale 0.5 as in the reference code (config `srl.pvp.loss_scale`). The trainer builds
the views (it knows the observation layout; see `privileged_indices`): each is the
encoder's PPO input or a `SlotView` of it, whose features the trainer's `encode` takes
from the PPO forward (which gets a view's first layer from the PPO input's product).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from pvp_jax.srl import SRLDims, SRLMethod, SRLState
from pvp_jax.srl.simsiam import init_predictor, siamese_loss


def privileged_indices(layout, terms) -> np.ndarray:
  """Flat indices of `terms` in the privileged-state layout; a missing term fails with
  the available names."""
  missing = [t for t in terms if t not in layout.names]
  if missing:
    raise ValueError(f"config key 'srl.pvp.privileged_terms' got {tuple(terms)!r}: "
                     f"{missing} not in the privileged_state layout; available terms: "
                     f"{list(layout.names)}")
  return layout.indices(tuple(terms))


class PvP(SRLMethod):
  name = "pvp"
  batch_keys = ("view_full", "view_masked")

  def __init__(self, config, compute_dtype: str = "float32"):
    self.dtype = jnp.dtype(compute_dtype)
    self.hidden = int(config.predictor_hidden)
    self.scale = float(config.loss_scale)
    self.privileged_terms = tuple(config.privileged_terms)
    self.next_step_privileged = bool(config.next_step_privileged)

  def init(self, rng, dims: SRLDims, encoder_params) -> SRLState:
    return init_predictor(rng, self.hidden, dims.feature_dim)

  def loss(self, params, extra, encode, encoder_params, batch, rng):
    z = encode(encoder_params, batch["view_full"])
    z_masked = encode(encoder_params, batch["view_masked"])
    return siamese_loss(self.hidden, self.scale, params, extra, z, z_masked, self.dtype)
