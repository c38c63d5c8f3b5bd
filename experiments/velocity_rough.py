"""LimX Oli velocity tracking on rough heightfield terrain (paper appendix)."""

import envs
from pvp_jax import config as base


def get_config():
  c = base.default_config()
  c.env.name = "LimX-Oli-31dof-Velocity-Rough"
  # The task's full ConfigDict, so --config.env.overrides.<key>=... is type-checked.
  c.env.overrides = envs.default_config(c.env.name)
  c.env.episode_length = 2000   # 20 s at 100 Hz
  return c
