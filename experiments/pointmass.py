"""PointMass-Velocity: a cheap pure-JAX control task with the humanoid task's structure
(proprio history, privileged velocity and mass). Trains in about a minute on a CPU; used
by the tests and for checking a change end to end before a long run."""

import envs
from pvp_jax import config as base


def get_config():
  c = base.default_config()
  c.env.name = "PointMass-Velocity"
  c.env.overrides = envs.default_config(c.env.name)
  c.num_envs = 64
  c.num_steps = 16
  c.num_iterations = 60
  c.network.policy_encoder = c.network.value_encoder = (64, 64)
  c.network.policy_head = c.network.value_head = (64,)
  c.log.every = 10
  c.checkpoint.every = 20
  return c
