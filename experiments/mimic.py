"""LimX Oli motion imitation of the shipped 20-clip library (envs/mimic, robots/oli/motions),
the paper's mimic task and PPO settings.

    python -m pvp_jax.train --config experiments/mimic.py --config.srl.method=pvp

Other clips: --config.env.overrides.motions=DIR (or comma-separated .npz files).
"""

import envs
from pvp_jax import config as base


def get_config():
  c = base.default_config()
  c.env.name = "LimX-Oli-31dof-Mimic"
  # The task's full ConfigDict, so --config.env.overrides.<key>=... is type-checked.
  c.env.overrides = envs.default_config(c.env.name)
  # 10 s episodes at 100 Hz; a clip's end comes first where less of it is left.
  c.env.episode_length = 1000
  # The velocity experiment's fast physics (dt 0.005 s, 4 / 8 solver iterations) and
  # backend choice (MuJoCo Warp on one GPU, MJX-JAX elsewhere).
  c.env.overrides.sim_dt = 0.005
  c.env.overrides.physics.iterations = 4
  c.env.overrides.physics.ls_iterations = 8
  c.env.overrides.physics.impl = "auto"
  # The SRL term in every 50th PPO iteration: the paper's best interval on this task.
  c.srl.interval = 50
  # PvP's privileged part on this task: the root's linear velocity and orientation.
  c.srl.pvp.privileged_terms = ("base_lin_vel", "base_orientation")
  return c
