"""Velocity tracking: LimX-Oli-31dof-Velocity (flat), LimX-Oli-31dof-Velocity-Rough
(heightfield) and Unitree-G1-29dof-Velocity. The task is `task.py`, its config (defaults
beside their checks) `config.py`; the robot, physics and episode machinery it builds on
is envs/humanoid.py and envs/physics.py."""

from envs.physics import resolve_impl, warp_installed  # the trainer reaches them here
from envs.registry import register
from envs.velocity.config import (base_config, g1_flat_config, joint_pattern_matches,
                                  oli_flat_config, oli_rough_config, validate_config)
from envs.velocity.task import FRAME_TERMS, METRIC_TERRAIN_LEVEL, VelocityEnv

__all__ = ["FRAME_TERMS", "METRIC_TERRAIN_LEVEL", "VelocityEnv", "base_config",
           "g1_flat_config", "joint_pattern_matches", "oli_flat_config", "oli_rough_config",
           "resolve_impl", "validate_config", "warp_installed"]

register("LimX-Oli-31dof-Velocity", VelocityEnv, oli_flat_config)
register("LimX-Oli-31dof-Velocity-Rough", VelocityEnv, oli_rough_config)
register("Unitree-G1-29dof-Velocity", VelocityEnv, g1_flat_config)
