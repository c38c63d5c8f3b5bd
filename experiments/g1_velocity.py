"""Unitree G1 velocity tracking on flat ground (paper appendix), 50 Hz policy."""

import envs
from pvp_jax import config as base


def get_config():
  c = base.default_config()
  c.env.name = "Unitree-G1-29dof-Velocity"
  # The task's full ConfigDict, so --config.env.overrides.<key>=... is type-checked.
  c.env.overrides = envs.default_config(c.env.name)
  c.env.episode_length = 1000   # 20 s at 50 Hz
  return c
