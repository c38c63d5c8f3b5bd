"""Unitree G1 motion imitation of the shipped G1 library (robots/g1/motions), 50 Hz policy.

    python -m pvp_jax.train --config experiments/g1_mimic.py --config.srl.method=pvp
"""

import envs
from pvp_jax import config as base


def get_config():
  c = base.default_config()
  c.env.name = "Unitree-G1-29dof-Mimic"
  c.env.overrides = envs.default_config(c.env.name)
  c.env.episode_length = 500    # 10 s at 50 Hz
  c.env.overrides.physics.impl = "auto"   # MuJoCo Warp on one GPU, MJX-JAX elsewhere
  c.srl.interval = 50
  c.srl.pvp.privileged_terms = ("base_lin_vel", "base_orientation")
  return c
