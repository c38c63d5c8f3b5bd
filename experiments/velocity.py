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
  # Fast physics (docs/performance.md): dt 0.005 s (2 substeps per control step) and
  # 4 / 8 solver iterations instead of 0.002 s and the robot file's 10 / 20, several
  # times the training throughput; policies trained on it match the 1 kHz MuJoCo
  # reference on every KPI (python -m pvp_jax.evaluate --physics both).
  c.env.overrides.sim_dt = 0.005
  c.env.overrides.physics.iterations = 4
  c.env.overrides.physics.ls_iterations = 8
  # MuJoCo Warp on a GPU (the faster backend there), MJX-JAX elsewhere; policies trained
  # on Warp walk and pass that check (docs/evaluation.md).
  # --config.env.overrides.physics.impl=jax (or warp) fixes the backend.
  c.env.overrides.physics.impl = "auto"
  # The SRL term in every 50th PPO iteration (the paper's best interval, its Q2): the SRL
  # methods then cost next to nothing over PPO, and their curves match or lead those with
  # it in every iteration (docs/performance.md). --config.srl.interval=1 runs the
  # synchronized updates.
  c.srl.interval = 50
  return c
