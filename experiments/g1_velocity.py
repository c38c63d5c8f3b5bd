"""Unitree G1 velocity tracking on flat ground (paper appendix), 50 Hz policy.

    python -m pvp_jax.train --config experiments/g1_velocity.py --config.srl.method=pvp

The recipe that walks (docs/envs.md; it trained robots/g1/policies/velocity_pvp): PPO +
PvP on MuJoCo Warp with a fall cost, the posture penalty on the joints a gait leaves
still, and two gait rewards, one for the feet's lift and one for their ground contact,
both timed by the observed clock. Without the contact term the feet did not follow the
clock: the policies walked in about half of the envs, or, with a larger yaw-rate weight,
only turned in place. With the robot-file defaults (the deviation penalty on all 29
joints, no fall cost, no gait reward) they stood still.
"""

import envs
from pvp_jax import config as base


def get_config():
  c = base.default_config()
  c.env.name = "Unitree-G1-29dof-Velocity"
  # The task's full ConfigDict, so --config.env.overrides.<key>=... is type-checked.
  c.env.overrides = envs.default_config(c.env.name)
  c.env.episode_length = 1000   # 20 s at 50 Hz
  c.num_envs = 8192             # Playground's G1 batch
  # MuJoCo Warp on a GPU (several times MJX-JAX's training throughput there; one GPU per
  # run: its contact pool is one array), MJX-JAX on a CPU, where Warp is much slower. --config.env.overrides.physics.impl=jax (or warp) fixes the backend.
  c.env.overrides.physics.impl = "auto"
  reward = c.env.overrides.reward
  reward.scales.termination = -200.0   # a fall costs 4 s of full tracking reward
  reward.scales.feet_phase = 1.0       # feet lift to the observed gait clock
  reward.scales.feet_contact_phase = 0.5   # and touch down in time with it (Unitree's 0.5)
  # Isaac Lab's G1 deviation groups: hip roll / yaw, waist, arms; the hip pitch, knee and
  # ankle joints a gait moves are left free.
  reward.joint_deviation_joints = ("(left|right)_hip_(roll|yaw)_joint", "waist_.+",
                                   "(left|right)_(shoulder|elbow|wrist)_.+")
  return c
