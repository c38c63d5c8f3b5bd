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
  # Fast physics (docs/benchmarks.md): dt 0.005 s (2 substeps per control step) and
  # 4 / 8 solver iterations instead of 0.002 s and the robot file's 10 / 20: 4.3x the
  # training throughput on an H100 (MJX-JAX). Policies trained on it match the 1 kHz
  # MuJoCo reference on every KPI (python -m pvp_jax.evaluate --physics both).
  c.env.overrides.sim_dt = 0.005
  c.env.overrides.physics.iterations = 4
  c.env.overrides.physics.ls_iterations = 8
  # MuJoCo Warp on a GPU, MJX-JAX elsewhere: PPO + PvP at 4096 envs trains at 912k env
  # steps/s on Warp against 321k on MJX-JAX (H100, same process), and a policy trained on
  # Warp (420M env steps, 8 minutes) walks and passes that check (docs/benchmarks.md,
  # 2026-12-22). --config.env.overrides.physics.impl=jax (or warp) fixes the backend.
  c.env.overrides.physics.impl = "auto"
  # The SRL term in every 50th PPO iteration (the paper's best interval, its Q2): PvP,
  # SimSiam and VAE then cost under 0.6% over PPO (4096 envs on Warp, H100) against
  # 11-15% with it in every iteration, SPR 1.7% (H200) against 37%, and the curves of
  # PvP, SimSiam and VAE match or lead those at 1 per env step (2 seeds each;
  # docs/benchmarks.md, 2026-12-23). --config.srl.interval=1 runs the synchronized
  # updates.
  c.srl.interval = 50
  return c
