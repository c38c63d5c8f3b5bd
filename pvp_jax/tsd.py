"""Teacher-student distillation baseline (paper appendix).

Phase 1 (iterations < tsd.teacher_iterations): PPO whose actor sees the privileged
state (the trainer builds the teacher's actor input). Phase 2: a proprio-only student
actor (same architecture) acts in the envs (DAgger-style: states visited by the
student) and is trained with MSE to the frozen teacher's mean actions. Both phases run
in the same jitted train step (lax.cond on the iteration).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from pvp_jax.networks import ActorCritic


def student_network(teacher: ActorCritic, proprio_dim: int) -> ActorCritic:
  """The teacher's architecture with the proprio input size (its value net is unused)."""
  return ActorCritic(actor_dim=proprio_dim, critic_dim=1, action_dim=teacher.action_dim,
                     policy_encoder_sizes=teacher.policy_encoder_sizes,
                     policy_head_sizes=teacher.policy_head_sizes,
                     value_encoder_sizes=(1,), value_head_sizes=(1,),
                     init_std=teacher.init_std, compute_dtype=teacher.compute_dtype,
                     matmul_align=teacher.matmul_align)


def init_student(net: ActorCritic, rng: jax.Array) -> dict:
  params = net.init(rng)
  return {"policy_encoder": params["policy_encoder"], "policy_head": params["policy_head"]}


def distill_loss(net: ActorCritic, params: dict, proprio: jax.Array,
                 teacher_action: jax.Array) -> jax.Array:
  """Mean squared error of the student's mean action (`ActorCritic.policy_mean`, which
  reads the actor part of the params only) to the teacher's (stop-gradient) one."""
  diff = net.policy_mean(params, proprio) - jax.lax.stop_gradient(teacher_action)
  return jnp.mean(diff ** 2)
