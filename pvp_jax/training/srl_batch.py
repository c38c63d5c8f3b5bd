"""SRL batch assembly: what the SRL loss of a minibatch sees, built from the rollout.

Data proportion p: the SRL loss of a minibatch sees its first `srl_rows` samples, about
p * B (a multiple of SRL_ROW_ALIGN rows where B allows, at least one). The minibatch is a
slice of a fresh permutation, so they are a uniform random subset of it, as with the
paper's random masking, and the SRL compute scales with p (a Bernoulli mask over the
whole minibatch would cost what p = 1 costs).

Inputs equal to the target encoder's PPO input are that very array (`shared_input_keys`),
and PvP's other views are `SlotView`s of it, so the PPO forward's features serve the SRL
loss too (`PPOUpdate._srl_encode` tells them by identity).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from pvp_jax import ppo
from pvp_jax.srl import SlotView, SRLMethod
from pvp_jax.srl.spr import window_valid

SRL_ROW_ALIGN = 128   # the SRL rows of a minibatch are a multiple of it (srl_rows)


def shared_input_keys(method: SRLMethod, encoder_key: str) -> tuple[str, ...]:
  """SRL batch keys whose value is the target encoder's PPO input: 'x' always, PvP's
  masked view [o ; 0] for the policy encoder, its full view s_t for the value encoder
  (same-step pairing). PvP's other views are SlotViews of it (see `_srl_batch`)."""
  keys = ["x"]
  if method.name == "pvp":
    if encoder_key == "policy_encoder":
      keys.append("view_masked")
    elif not method.next_step_privileged:
      keys.append("view_full")
  return tuple(keys)


def _encoder_inputs(batch: ppo.PPOBatch) -> dict:
  """The minibatch's encoder inputs by encoder name (the batch's own arrays: the SRL
  batch refers to them by identity)."""
  return {"policy_encoder": batch.actor_obs, "value_encoder": batch.critic_obs}


class SRLBatch:
  """The Trainer's SRL batch assembly (reads config, method, encoder_key, pvp_indices,
  pvp_columns of the Trainer)."""

  def _srl_data(self, nobs, encoder_input, traj, next_nobs) -> dict:
    """Per-rollout SRL inputs [T, N, ...] (the minibatch gathers from them); encoder_input
    is the target encoder's PPO input [T, N, D]. Inputs equal to it are not stored for
    the minibatch (see shared_input_keys); SPR's windows gather from it. PvP's other
    views differ from it only in the slot: only the slot's values [T, N, k] are stored."""
    data = {}
    if self.method.name == "pvp" and "view_full" not in shared_input_keys(
        self.method, self.encoder_key):
      # Same-time pairing by default; the reference code's o_t with priv_{t+1} on option.
      priv_source = (next_nobs["privileged_state"] if self.method.next_step_privileged
                     else nobs["privileged_state"])
      data["privileged_part"] = priv_source[..., self.pvp_indices]
    if self.method.sequence_horizon:   # SPR's windows over x and action
      data.update(x=encoder_input, action=traj["action"], done=traj["done"],
                  valid=window_valid(traj["done"], self.method.sequence_horizon))
    return data

  def srl_rows(self, minibatch_size: int) -> int:
    """How many samples of a minibatch the SRL loss sees (data proportion p): p B rounded
    to a multiple of SRL_ROW_ALIGN where the minibatch has that many. The rows are the
    contracting dimension of the SRL layers' weight gradients, and GPU GEMMs slow down
    when it is not a multiple of their tile (docs/performance.md)."""
    p = float(self.config.srl.data_proportion)
    if p >= 1.0 or minibatch_size < SRL_ROW_ALIGN:
      return max(1, round(p * minibatch_size))
    aligned = round(p * minibatch_size / SRL_ROW_ALIGN) * SRL_ROW_ALIGN
    return min(max(aligned, SRL_ROW_ALIGN), minibatch_size)

  def _srl_batch(self, srl_data, encoder_input, idx, num_envs) -> dict:
    """The method's batch for the minibatch's first idx.size samples (idx: their rollout
    indices t * num_envs + n into srl_data [T, N, ...]; or per block, idx [D, b] into
    srl_data [D, T, N / D, ...] for all the minibatch's rows, block-major;
    encoder_input: the whole minibatch's PPO input). Keys equal to the PPO input get that
    very array (its first rows when idx is shorter), PvP's other views SlotViews of it
    (the slot replaced by the privileged part or by zeros), so `_srl_encode` can hand
    the method features of the PPO forward."""
    horizon = self.method.sequence_horizon
    per_block = idx.ndim == 2
    t, n = idx // num_envs, idx % num_envs
    shared = shared_input_keys(self.method, self.encoder_key)
    rows = idx.size
    shared_input = encoder_input if rows == encoder_input.shape[0] else encoder_input[:rows]
    batch = {key: shared_input for key in self.method.batch_keys if key in shared}
    if self.method.name == "pvp":
      cols = self.pvp_columns
      if "view_full" not in shared:
        batch["view_full"] = SlotView(
            encoder_input, _take(srl_data["privileged_part"], t, n, per_block), cols)
      if "view_masked" not in shared:
        batch["view_masked"] = SlotView(
            encoder_input, jnp.zeros((rows, len(cols)), encoder_input.dtype), cols)
    if horizon:
      num_steps = srl_data["done"].shape[-2]
      ts = jnp.clip(t[..., None] + jnp.arange(horizon + 1), 0, num_steps - 1)
      batch["seq_x"] = _take(srl_data["x"], ts, n[..., None], per_block)
      batch["seq_action"] = _take(srl_data["action"], ts[..., :horizon], n[..., None],
                                  per_block)
      batch["seq_valid"] = _take(srl_data["valid"], t, n, per_block)
    return batch


def _take(data, t, n, per_block: bool):
  """data[t, n]; per block, data [D, T, N / D, ...] with t, n [D, b, ...] -> rows
  [D * b, ...], block-major (each block's gather on its own device)."""
  if not per_block:
    return data[t, n]
  rows = jax.vmap(lambda x, t, n: x[t, n])(data, t, n)
  return rows.reshape((-1,) + rows.shape[2:])
