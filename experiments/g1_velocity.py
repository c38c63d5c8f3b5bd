"""Unitree G1 velocity tracking on flat ground (paper appendix), 50 Hz policy.

    python -m pvp_jax.train --config experiments/g1_velocity.py --config.srl.method=pvp

The recipe that walks (docs/benchmarks.md, 2026-12-20): PPO + PvP on MuJoCo Warp with a
fall cost, the posture penalty on the joints a gait leaves still, and the gait reward. Two
of three seeds of 8192 envs walked after about 400M env steps (about 20 min on an H200;
the third was stopped at 181M): 8 and 7 of 16 deterministic envs covered more than 1 m in
10 s, none fell, and both policies passed the 1 kHz MuJoCo check. The robot-file defaults
(the deviation penalty on all 29 joints, no fall cost, no gait reward) stood still.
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
  # MuJoCo Warp on a GPU (4.9x MJX-JAX's training throughput for G1 at 8192 envs, H200;
  # one GPU per run: its contact pool is one array), MJX-JAX on a CPU, where Warp runs
  # 10x slower. --config.env.overrides.physics.impl=jax (or warp) fixes the backend.
  c.env.overrides.physics.impl = "auto"
  reward = c.env.overrides.reward
  reward.scales.termination = -200.0   # a fall costs 4 s of full tracking reward
  reward.scales.feet_phase = 1.0       # feet lift to the observed gait clock
  # Isaac Lab's G1 deviation groups: hip roll / yaw, waist, arms; the hip pitch, knee and
  # ankle joints a gait moves are left free.
  reward.joint_deviation_joints = ("(left|right)_hip_(roll|yaw)_joint", "waist_.+",
                                   "(left|right)_(shoulder|elbow|wrist)_.+")
  return c
