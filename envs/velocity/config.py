"""Config of the velocity-tracking tasks: the humanoid sections (envs/humanoid.py) plus
the observations, the command and the reward, each section's defaults beside its
checks. `validate_config` fails fast, naming the key, the value and the allowed range."""

from __future__ import annotations

import re
from collections.abc import Sequence

import ml_collections
import numpy as np

from envs import humanoid
from envs.checks import check, check_range, fail
from robots.common import RobotSpec


# ---------------------------------------------------------------------- observations

def observation_config() -> dict:
  return dict(
      history_length=5,           # proprio frames, newest first
      gait_obs=True,              # False drops the gait term (510 = LimX's released input)
      gait=dict(base_frequency=0.8, frequency_per_vx=0.15, offset=0.5, height=0.12),
      obs_scales=dict(base_lin_vel=1.0, base_ang_vel=0.25, projected_gravity=1.0,
                      velocity_commands=1.0, joint_pos=1.0, joint_vel=0.05),
      noise=dict(enabled=True, base_ang_vel=0.2, projected_gravity=0.05, joint_pos=0.01,
                 joint_vel=1.5),
      privileged=dict(feet_contact=False, friction=False, mass_offsets=False,
                      height_samples=False),
  )


def check_observations(cfg: ml_collections.ConfigDict) -> None:
  check(isinstance(cfg.history_length, int) and cfg.history_length >= 1,
        "history_length", cfg.history_length, "an integer >= 1")
  g = cfg.gait
  check(g.base_frequency > 0, "gait.base_frequency", g.base_frequency, "> 0")
  check(g.frequency_per_vx >= 0, "gait.frequency_per_vx", g.frequency_per_vx, ">= 0")
  check(0 <= g.offset <= 1, "gait.offset", g.offset, "[0, 1]")
  check(g.height >= 0, "gait.height", g.height, ">= 0")
  for k, v in cfg.obs_scales.items():
    check(v > 0, f"obs_scales.{k}", v, "> 0")
  for k, v in cfg.noise.items():
    if k != "enabled":
      check(v >= 0, f"noise.{k}", v, ">= 0")
  check(not cfg.privileged.height_samples or cfg.terrain.enabled, "privileged.height_samples",
        cfg.privileged.height_samples, "False unless terrain.enabled")


# --------------------------------------------------------------------------- command

def command_config() -> dict:
  # resample_at_reset: Brax's AutoResetWrapper restores each env's first reset, command
  # included; True draws a new command from an episode's second step (as Isaac Lab
  # resamples at every reset), False keeps the restored one for resample_time
  return dict(resample_time=10.0, lin_vel_x=(-0.5, 1.0), lin_vel_y=(-0.3, 0.3),
              ang_vel_yaw=(-1.0, 1.0), standing_fraction=0.1, resample_at_reset=False)


def check_command(cfg: ml_collections.ConfigDict) -> None:
  c = cfg.command
  check(c.resample_time >= cfg.ctrl_dt, "command.resample_time", c.resample_time,
        f">= ctrl_dt={cfg.ctrl_dt}")
  for k in ("lin_vel_x", "lin_vel_y", "ang_vel_yaw"):
    check_range(f"command.{k}", c[k])
  check(0 <= c.standing_fraction <= 1, "command.standing_fraction", c.standing_fraction,
        "[0, 1]")


# ---------------------------------------------------------------------------- reward

POSITIVE_TERMS = ("tracking_lin_vel", "tracking_ang_vel", "feet_phase", "feet_contact_phase")


def reward_scales() -> dict[str, float]:
  """The weights of the paper's velocity reward table, then `termination`, `feet_phase`
  and `feet_contact_phase` (beyond the table, 0 by default). Base height is a penalty on
  (h - h*)^2, so it weighs -0.5: the table's +0.5 would reward leaving the target."""
  return dict(tracking_lin_vel=1.0, tracking_ang_vel=0.5, base_height=-0.5,
              lin_vel_z=-2e-3, ang_vel_xy=-0.15, action_smoothness=-2.5e-3,
              joint_vel=-1e-3, joint_acc=-5e-7, joint_deviation=-0.1,
              joint_power=-2.5e-7, joint_torque=-4e-7, joint_pos_limits=-0.2,
              joint_vel_limits=-0.025, termination=0.0, feet_phase=0.0,
              feet_contact_phase=0.0)


def reward_config(stand_height: float, joint_vel_limit: float) -> dict:
  return dict(scales=reward_scales(), scale_by_ctrl_dt=True,
              tracking_lin_vel_sigma=0.35, tracking_ang_vel_sigma=0.35,
              feet_phase_sigma=0.07,    # m; 2 sigma^2 = 0.01 m^2, as Playground's
              base_height_target=stand_height,
              soft_joint_pos_limit_factor=0.9, soft_joint_vel_limit_factor=0.9,
              joint_vel_limit=joint_vel_limit,   # 0: the robot's VELOCITY_LIMIT
              # regular expressions (Isaac Lab style, full match) of the joints
              # whose deviation is penalised; empty: all joints
              joint_deviation_joints=())


def check_reward(cfg: ml_collections.ConfigDict, spec: RobotSpec,
                 has_velocity_limits: bool) -> None:
  r = cfg.reward
  humanoid.check_reward_scales(r.scales, POSITIVE_TERMS)
  for k in ("tracking_lin_vel_sigma", "tracking_ang_vel_sigma", "feet_phase_sigma"):
    check(r[k] > 0, f"reward.{k}", r[k], "> 0")
  check(r.base_height_target > 0, "reward.base_height_target", r.base_height_target, "> 0")
  humanoid.check_soft_limits(cfg, ("soft_joint_pos_limit_factor",
                                   "soft_joint_vel_limit_factor"), has_velocity_limits)
  patterns = tuple(r.joint_deviation_joints)
  try:
    matches = joint_pattern_matches(patterns, spec.joint_names)
  except (re.error, TypeError) as e:
    fail("reward.joint_deviation_joints", patterns,
         f"regular expressions ({getattr(e, 'pattern', patterns)!r}: {e})")
  for pattern, row in zip(patterns, matches):
    check(row.any(), "reward.joint_deviation_joints", patterns,
          f"regular expressions that each fully match a joint name of {spec.name} "
          f"({pattern!r} matches none): {list(spec.joint_names)}")


def joint_pattern_matches(patterns: Sequence[str], joint_names: Sequence[str]) -> np.ndarray:
  """[pattern, joint] booleans: which joints each regular expression fully matches."""
  return np.array([[re.fullmatch(p, n) is not None for n in joint_names] for p in patterns],
                  dtype=bool).reshape(len(patterns), len(joint_names))


# ----------------------------------------------------------------------------- tasks

def base_config(robot: str, ctrl_dt: float, stand_height: float,
                joint_vel_limit: float) -> ml_collections.ConfigDict:
  """Defaults shared by the velocity tasks; `stand_height` is the robot's pelvis height
  in its stand pose (target of the base-height penalty, scale of the fall threshold)."""
  return ml_collections.ConfigDict(dict(
      **humanoid.default_config(robot, ctrl_dt, stand_height),
      **observation_config(),
      command=command_config(),
      reward=reward_config(stand_height, joint_vel_limit),
  ))


def validate_config(cfg: ml_collections.ConfigDict, spec: RobotSpec,
                    has_velocity_limits: bool) -> None:
  """Fails fast, naming the key, the value and the allowed range."""
  humanoid.check_config(cfg, ("reward.base_height_target", cfg.reward.base_height_target))
  check_observations(cfg)
  check_command(cfg)
  check_reward(cfg, spec, has_velocity_limits)


def oli_flat_config() -> ml_collections.ConfigDict:
  from robots.oli import constants
  return base_config("oli", 0.01, float(constants.STAND_BASE_HEIGHT), 0.0)


def oli_rough_config() -> ml_collections.ConfigDict:
  cfg = oli_flat_config()
  cfg.terrain.enabled = True
  cfg.terrain.curriculum = True
  cfg.terrain.max_spawn_level = 2   # the first levels; the curriculum takes envs higher
  cfg.privileged.height_samples = True
  return cfg


def g1_flat_config() -> ml_collections.ConfigDict:
  from robots.g1 import constants
  cfg = base_config("g1", 0.02, float(constants.STAND_BASE_HEIGHT), 0.0)
  # A faster clock than Oli's (LimX's 0.8 Hz): at 0.8 + 0.15 |vx| Hz a G1 walking at
  # 1 m/s would take 0.53 m steps. 1.25 + 0.25 |vx| spans MuJoCo Playground's G1 range
  # (1.25-1.5 Hz): 0.33 m steps at 1 m/s.
  cfg.gait.base_frequency, cfg.gait.frequency_per_vx = 1.25, 0.25
  return cfg
