"""Teacher-student distillation, phase 2 (see pvp_jax.tsd): the proprio-only student
regresses the frozen teacher's mean actions on the states it visited."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import optax

from pvp_jax import tsd
from pvp_jax.training.minibatches import epochs, reduce_stats, take, to_blocks
from pvp_jax.training.state import LearnerState


class Distill:
  """The Trainer's student update (reads config, net, student_net, student_optimizer)."""

  def _distill_update(self, learner: LearnerState, traj: dict):
    """One seed's epochs x minibatches of the distillation loss on a rollout."""
    nobs = self.normalize(learner.obs_norm, traj["obs"])  # statistics frozen in phase 2
    num_steps, num_envs = traj["done"].shape
    blocks = self.shuffle_blocks
    as_blocks = lambda x: self._constrain_blocks(to_blocks(x, blocks))  # noqa: E731
    proprio = as_blocks(nobs["state"])
    teacher_action = self.net.policy_mean(learner.params, as_blocks(self.actor_input(nobs)))

    def minibatch(learner, idx, key):
      del key
      loss, grads = jax.value_and_grad(functools.partial(tsd.distill_loss, self.student_net))(
          learner.student, self._constrain_blocks(take(proprio, idx)),
          self._constrain_blocks(take(teacher_action, idx)))
      finite = jnp.isfinite(loss) & jnp.isfinite(optax.tree.norm(grads))
      updates, opt_state = self.student_optimizer.update(grads, learner.student_opt_state,
                                                         learner.student)
      new = learner.replace(student=optax.apply_updates(learner.student, updates),
                            student_opt_state=opt_state)
      learner = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, learner)
      return learner, {"tsd/distill_loss": loss,
                       "learner/nonfinite_skips": 1.0 - finite.astype(jnp.float32)}

    learner, stats = epochs(learner, minibatch, num_steps * num_envs,
                            int(self.config.tsd.num_epochs), int(self.config.tsd.num_minibatches),
                            blocks)
    return learner, {**reduce_stats(stats), "ppo/lr": learner.lr}
