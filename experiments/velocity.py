"""LimX Oli velocity tracking on flat ground, the paper's main task and PPO settings.

    python -m pvp_jax.train --config experiments/velocity.py --config.srl.method=pvp
"""

import envs
from pvp_jax import config as base


def get_config():
  c = base.default_config()
  c.env.name = "LimX-Oli-31dof-Velocity"
  # The task's full ConfigDict, so --config.env.overrides.<key>=... is type-checked.
  c.env.overrides = envs.default_config(c.env.name)
  c.env.episode_length = 2000   # 20 s at 100 Hz
  return c
