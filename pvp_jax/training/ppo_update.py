"""The PPO (+SRL) update of one rollout: GAE, then epochs x minibatches of the PPO loss
plus coef * the SRL loss, with the SRL interval gate.

SRL gate: the SRL term is on in iterations with iteration % srl.interval == 0. With
interval > 1 the update holds two branches under lax.cond on the (seed-shared)
iteration: the off branch never touches the SRL parameters, their optimiser state or
EMA targets (and skips the SRL compute).
"""

from __future__ import annotations

import functools
from typing import Callable

import jax
import jax.numpy as jnp
import optax
from brax.training.acme import running_statistics

from pvp_jax import ppo
from pvp_jax.gae import bootstrap_timeouts, compute_gae
from pvp_jax.srl import SlotView, SRLState
from pvp_jax.training.minibatches import (env_blocks, epochs, global_indices, reduce_stats,
                                         take, to_blocks)
from pvp_jax.training.srl_batch import _encoder_inputs, shared_input_keys
from pvp_jax.training.state import LearnerState


def cond_with_metrics(pred, true_fn, false_fn, operand):
  """lax.cond whose branches return (state, metrics) with different metric keys: a key
  missing from one branch is filled with zeros there."""
  shapes_t = jax.eval_shape(true_fn, operand)[1]
  shapes_f = jax.eval_shape(false_fn, operand)[1]
  keys = sorted(set(shapes_t) | set(shapes_f))
  shapes = {**shapes_f, **shapes_t}

  def complete(fn):
    def wrapped(x):
      state, metrics = fn(x)
      return state, {k: metrics[k].astype(shapes[k].dtype) if k in metrics
                     else jnp.zeros(shapes[k].shape, shapes[k].dtype) for k in keys}
    return wrapped

  return jax.lax.cond(pred, complete(true_fn), complete(false_fn), operand)


class PPOUpdate:
  """The Trainer's PPO(+SRL) update (reads config, net, method, the optimisers, the
  observation inputs and the SRL batch assembly of the Trainer)."""

  def _ppo_update(self, state, learner, traj, last_obs):
    """GAE + epochs x minibatches for all seeds, with the SRL interval gate."""
    last_value = jax.vmap(lambda l, o: self.net.value(
        l.params, self.critic_input(self.normalize(l.obs_norm, o))))(state.learner, last_obs)
    on_branch = functools.partial(self._update_all, srl_on=True)
    off_branch = functools.partial(self._update_all, srl_on=False)
    args = (learner, traj, last_value)
    if self.method is None:
      return off_branch(args)
    if int(self.config.srl.interval) == 1:
      return on_branch(args)
    gate = state.iteration % int(self.config.srl.interval) == 0
    return cond_with_metrics(gate, on_branch, off_branch, args)

  def _update_all(self, args, srl_on: bool):
    learner, traj, last_value = args
    return jax.vmap(functools.partial(self._update, srl_on=srl_on))(learner, traj, last_value)

  def _update(self, learner: LearnerState, traj: dict, last_value, srl_on: bool):
    """One seed's update: rewards -> GAE -> the sample blocks -> the minibatches."""
    cfg = self.config.ppo
    num_steps, num_envs = traj["done"].shape
    rewards = traj["reward"]
    if cfg.normalize_rewards:
      reward_norm, rewards = ppo.normalize_rewards(learner.reward_norm, rewards, traj["done"],
                                                   float(cfg.gamma))
      learner = learner.replace(reward_norm=reward_norm)
    if cfg.bootstrap_timeouts:
      rewards = bootstrap_timeouts(rewards, traj["truncation"], traj["final_value"],
                                   float(cfg.gamma))
    advantages, targets = compute_gae(rewards, traj["value"], traj["done"], last_value,
                                      float(cfg.gamma), float(cfg.gae_lambda))
    if cfg.normalize_advantages:
      advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

    nobs = self.normalize(learner.obs_norm, traj["obs"])
    encoder_inputs = {"policy_encoder": self.actor_input(nobs),
                      "value_encoder": self.critic_input(nobs)}
    blocks = self.shuffle_blocks
    as_blocks = lambda x: self._constrain_blocks(to_blocks(x, blocks))  # noqa: E731
    log_std = learner.params["log_std"]
    samples = ppo.PPOBatch(
        actor_obs=as_blocks(encoder_inputs["policy_encoder"]),
        critic_obs=as_blocks(encoder_inputs["value_encoder"]),
        action=as_blocks(traj["action"]), log_prob=as_blocks(traj["log_prob"]),
        mean=as_blocks(traj["mean"]),
        log_std=jnp.broadcast_to(log_std, (blocks, num_steps * num_envs // blocks)
                                 + log_std.shape),
        value=as_blocks(traj["value"]), advantage=as_blocks(advantages),
        target=as_blocks(targets))
    srl_data = None
    if srl_on and self.method is not None:
      next_nobs = self.normalize(learner.obs_norm, traj["next_obs"]) if "next_obs" in traj else None
      srl_data = self._srl_data(nobs, encoder_inputs[self.encoder_key], traj, next_nobs)

    def minibatch(learner, idx, key):
      return self._minibatch_update(learner, samples, srl_data, idx, key, num_envs, srl_on)

    learner, stats = epochs(learner, minibatch, num_steps * num_envs, int(cfg.num_epochs),
                            int(cfg.num_minibatches), blocks)
    if self.config.normalize_observations:
      learner = learner.replace(obs_norm=running_statistics.update(
          learner.obs_norm, traj["obs"], std_min_value=1e-2))
    metrics = reduce_stats(stats)
    metrics["ppo/lr"] = learner.lr
    metrics["ppo/action_std"] = jnp.exp(learner.params["log_std"]).mean()
    metrics["srl/active"] = jnp.asarray(float(srl_on and self.method is not None))
    return learner, metrics

  def _minibatch_update(self, learner: LearnerState, samples, srl_data, idx, key,
                        num_envs: int, srl_on: bool):
    """One Adam step on the minibatch idx [D, B / D] (block-local indices, see
    minibatches.py) of `samples` (blocks [D, T N / D, ...])."""
    cfg = self.config.ppo
    batch = jax.tree.map(lambda x: self._constrain_blocks(take(x, idx)), samples)
    use_srl = srl_on and self.method is not None
    srl_batch = (self._minibatch_srl_batch(srl_data, _encoder_inputs(batch)[self.encoder_key],
                                           idx, num_envs)
                 if use_srl else None)
    srl_params = learner.srl.params if use_srl else None
    loss_fn = functools.partial(self._loss, srl_extra=learner.srl.extra if use_srl else None,
                                batch=batch, srl_batch=srl_batch, rng=key)
    (total, (losses, srl_loss, extra, aux)), (grads, srl_grads) = jax.value_and_grad(
        loss_fn, argnums=(0, 1), has_aux=True)(learner.params, srl_params)
    grad_norm = optax.tree.norm(grads)  # inf / nan when any gradient is: skip the update
    finite = (jnp.isfinite(total) & jnp.isfinite(grad_norm)
              & jnp.isfinite(optax.tree.norm(srl_grads)))

    lr = learner.lr
    if cfg.lr_schedule == "adaptive":
      lr = ppo.adaptive_lr(lr, losses["kl"], float(cfg.desired_kl), float(cfg.lr_factor),
                           float(cfg.lr_min), float(cfg.lr_max))
    updates, opt_state = self.optimizer.update(grads, ppo.with_lr(learner.opt_state, lr),
                                               learner.params)
    new = learner.replace(params=optax.apply_updates(learner.params, updates),
                          opt_state=opt_state, lr=lr)
    if use_srl:
      srl_updates, srl_opt_state = self.srl_optimizer.update(
          srl_grads, ppo.with_lr(learner.srl_opt_state, lr), srl_params)
      new_srl_params = optax.apply_updates(srl_params, srl_updates)
      new_extra = self.method.post_update(extra, new_srl_params, new.params[self.encoder_key])
      new = new.replace(srl=SRLState(params=new_srl_params, extra=new_extra),
                        srl_opt_state=srl_opt_state)
    learner = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, learner)

    stats = {f"ppo/{k}": v for k, v in losses.items()}
    stats["ppo/grad_norm"] = grad_norm
    stats["ppo/total_loss"] = total
    stats["learner/nonfinite_skips"] = 1.0 - finite.astype(jnp.float32)
    if use_srl:
      stats["srl/loss"] = srl_loss
      stats.update({f"srl/{k}": v for k, v in aux.items()})
    return learner, stats

  def _minibatch_srl_batch(self, srl_data, encoder_input, idx, num_envs: int) -> dict:
    """The SRL batch of the minibatch idx [D, B / D]: per block when the SRL loss sees
    every row (the gathers stay on each device), else of the minibatch's first srl_rows
    rows, whose SRL inputs are gathered by their rollout indices (across the blocks when
    there are several)."""
    size = idx.size
    rows = self.srl_rows(size)
    if idx.shape[0] > 1 and rows == size:
      per_block = {k: env_blocks(v, idx.shape[0]) for k, v in srl_data.items()}
      return self._srl_batch(per_block, encoder_input, idx, num_envs // idx.shape[0])
    return self._srl_batch(srl_data, encoder_input, global_indices(idx, num_envs)[:rows],
                           num_envs)

  def _loss(self, params, srl_params, srl_extra, batch: ppo.PPOBatch, srl_batch, rng):
    """PPO loss of a minibatch, plus coef * SRL loss unless srl_batch is None (built by
    `_srl_batch` from this `batch`). Returns (total, (ppo losses, srl loss, SRL extra,
    SRL aux)). The target encoder's PPO forward also gives the SlotViews' features."""
    cfg = self.config.ppo
    name = self.encoder_key
    inputs = _encoder_inputs(batch)
    views = [v for v in (srl_batch or {}).values() if isinstance(v, SlotView)]
    features, view_features = {}, []
    for k, x in inputs.items():
      if k == name and views:   # one pass for the PPO input and the SRL views
        features[k], view_features = self.net.encode_with_views(k, params[k], x, views)
      else:
        features[k] = self.net.encode(k, params[k], x)
    mean = self.net.policy_head(params, features["policy_encoder"])
    value = self.net.value_head(params, features["value_encoder"])
    losses = ppo.ppo_losses(mean, params["log_std"], value, batch, float(cfg.clip_eps),
                            float(cfg.value_clip))
    total = ppo.ppo_total_loss(losses, float(cfg.value_coef), float(cfg.entropy_coef))
    extra, aux = None, {}
    srl_loss = jnp.zeros(())
    if srl_batch is not None:
      known = [(inputs[name], features[name]), *zip(views, view_features)]
      shared = [srl_batch[k] for k in shared_input_keys(self.method, name) if k in srl_batch]
      if shared and shared[0] is not inputs[name]:   # data proportion < 1: its first rows
        known.append((shared[0], features[name][:shared[0].shape[0]]))
      encode = self._srl_encode(params[name], known)
      srl_loss, (extra, aux) = self.method.loss(
          srl_params, srl_extra, encode, params[name], srl_batch, rng)
      total = total + float(self.config.srl.coef) * srl_loss
    return total, (losses, srl_loss, extra, aux)

  def _srl_encode(self, encoder_params, known) -> Callable:
    """The SRL target encoder. On the online params and an input of `known` ((input,
    features) pairs of the PPO forward: its PPO input, or its first rows, and SlotViews
    of it, the same objects as in `_srl_batch`) it returns those features: the encoder
    then runs and backpropagates once for both losses instead of once per input. Other
    calls (other params, other inputs) encode the materialised input."""
    def encode(params, x):
      if params is encoder_params:
        for key, features in known:
          if x is key:
            return features
      if isinstance(x, SlotView):
        x = x.materialize()
      return self.net.encode(self.encoder_key, params, x)
    return encode
