"""Config of the motion-imitation tasks: the humanoid sections (envs/humanoid.py) plus the
motions, start sampling, tracking terminations, observations and the reward, each
section's defaults beside its checks."""

from __future__ import annotations

import ml_collections

from envs import humanoid
from envs.checks import check
from envs.mimic.reference import LIBRARY


# --------------------------------------------------------------------------- motions

def motion_config() -> dict:
  return dict(
      motions=LIBRARY,   # "library", a folder of clips, or comma-separated npz files/folders
      start=dict(
          adaptive=True,          # draw starts toward where episodes fail (BeyondMimic)
          bin_s=1.0,              # seconds of clip per start bin
          uniform_fraction=0.1,   # share of starts drawn uniformly over all bins
          failure_decay=0.05,     # per failed episode: failures <- (1 - d) failures + d hit
          kernel=(1.0, 0.8, 0.64),  # weight of failures 0, 1, 2 bins after a start bin
      ),
  )


def check_motions(cfg: ml_collections.ConfigDict) -> None:
  check(isinstance(cfg.motions, str) and cfg.motions.strip() != "", "motions", cfg.motions,
        f"{LIBRARY!r}, a folder of clips or comma-separated .npz files")
  s = cfg.start
  check(s.bin_s >= cfg.ctrl_dt, "start.bin_s", s.bin_s, f">= ctrl_dt={cfg.ctrl_dt}")
  check(0 <= s.uniform_fraction <= 1, "start.uniform_fraction", s.uniform_fraction, "[0, 1]")
  check(0 < s.failure_decay <= 1, "start.failure_decay", s.failure_decay, "(0, 1]")
  kernel = tuple(s.kernel)
  check(len(kernel) >= 1 and all(isinstance(w, (int, float)) and w >= 0 for w in kernel)
        and sum(kernel) > 0, "start.kernel", kernel,
        "a non-empty tuple of weights >= 0, not all 0")


# ---------------------------------------------------------------------- terminations

def tracking_termination_config() -> dict:
  """BeyondMimic's thresholds: the episode ends when the robot leaves its reference."""
  return dict(anchor_height=0.25,        # m, |root z - reference root z|
              anchor_orientation=0.8,    # |gravity z in the root frame - the reference's|
              end_effector_height=0.25)  # m, |z - reference z| of a hand or foot


def check_tracking_termination(cfg: ml_collections.ConfigDict) -> None:
  t = cfg.termination
  check(t.anchor_height > 0, "termination.anchor_height", t.anchor_height, "> 0 m")
  check(0 < t.anchor_orientation <= 2, "termination.anchor_orientation",
        t.anchor_orientation, "(0, 2] (a difference of unit-vector components)")
  check(t.end_effector_height > 0, "termination.end_effector_height",
        t.end_effector_height, "> 0 m")


# ---------------------------------------------------------------------- observations

def observation_config() -> dict:
  return dict(
      obs_scales=dict(base_lin_vel=1.0, base_ang_vel=0.25, projected_gravity=1.0,
                      joint_pos=1.0, joint_vel=0.05),
      noise=dict(enabled=True, base_ang_vel=0.2, projected_gravity=0.05, joint_pos=0.01,
                 joint_vel=1.5),
  )


def check_observations(cfg: ml_collections.ConfigDict) -> None:
  for k, v in cfg.obs_scales.items():
    check(v > 0, f"obs_scales.{k}", v, "> 0")
  for k, v in cfg.noise.items():
    if k != "enabled":
      check(v >= 0, f"noise.{k}", v, ">= 0")


# ---------------------------------------------------------------------------- reward

POSITIVE_TERMS = ("joint_pos_tracking", "feet_distance_tracking", "waist_tracking",
                  "anchor_pos_tracking", "anchor_ori_tracking", "body_pos_tracking")


def reward_scales() -> dict[str, float]:
  """The weights of the paper's mimic reward table, in its order; then BeyondMimic's root
  and body tracking terms, off (0) as the paper has them (BeyondMimic weighs them 0.5,
  0.5 and 1.0)."""
  return dict(joint_pos_tracking=2.0, feet_distance_tracking=0.5, waist_tracking=0.5,
              action_rate=-1e-3, joint_vel=-5e-4, joint_acc=-1e-7, joint_torque=-1e-5,
              joint_pos_limits=-1.0, joint_torque_limits=-0.01, joint_vel_limits=-0.2,
              anchor_pos_tracking=0.0, anchor_ori_tracking=0.0, body_pos_tracking=0.0)


def reward_config() -> dict:
  """The paper gives no sigmas. joint_pos_tracking_sigma: an error of 0.1 rad on every
  joint of Oli (a summed square of 0.31 rad^2) gives 0.54 of the term's maximum.
  feet_distance_sigma (m^2, the table's exp(-|d - d_ref|^2 / sigma)): 0.1 m off gives
  0.37. The waist term is the table's exp(-sum |delta - delta_ref|), no sigma. The
  optional root and body terms take BeyondMimic's: 0.3 m, 0.4 rad, 0.3 m."""
  return dict(scales=reward_scales(), scale_by_ctrl_dt=True,
              joint_pos_tracking_sigma=0.5, feet_distance_sigma=0.01,
              anchor_pos_sigma=0.3, anchor_ori_sigma=0.4, body_pos_sigma=0.3,
              waist_joints=("waist_roll_joint", "waist_pitch_joint"),
              soft_joint_pos_limit_factor=0.9, soft_joint_vel_limit_factor=0.9,
              soft_torque_limit_factor=0.9,
              joint_vel_limit=0.0)   # 0: the robot's VELOCITY_LIMIT


def check_reward(cfg: ml_collections.ConfigDict, joint_names: tuple[str, ...],
                 has_velocity_limits: bool) -> None:
  r = cfg.reward
  humanoid.check_reward_scales(r.scales, POSITIVE_TERMS)
  for k in ("joint_pos_tracking_sigma", "feet_distance_sigma", "anchor_pos_sigma",
            "anchor_ori_sigma", "body_pos_sigma"):
    check(r[k] > 0, f"reward.{k}", r[k], "> 0")
  missing = [j for j in r.waist_joints if j not in joint_names]
  check(len(r.waist_joints) > 0 and not missing, "reward.waist_joints", tuple(r.waist_joints),
        f"joint names of {cfg.robot!r} ({missing} are not): {list(joint_names)}")
  humanoid.check_soft_limits(cfg, ("soft_joint_pos_limit_factor", "soft_joint_vel_limit_factor",
                                   "soft_torque_limit_factor"), has_velocity_limits)


# ----------------------------------------------------------------------------- tasks

def base_config(robot: str, ctrl_dt: float, stand_height: float) -> ml_collections.ConfigDict:
  cfg = dict(**humanoid.default_config(robot, ctrl_dt, stand_height), **motion_config(),
             **observation_config(), reward=reward_config())
  cfg["termination"].update(tracking_termination_config())
  # The base's tilt limit judges the pelvis against the vertical, but the library's kicks
  # and spins tilt it up to 96 degrees: here the tracking terminations judge orientation
  # against the reference, and the base's check only catches a robot upside down.
  cfg["termination"]["max_tilt"] = 3.0
  cfg["stand_height"] = stand_height
  return ml_collections.ConfigDict(cfg)


def validate_config(cfg: ml_collections.ConfigDict, joint_names: tuple[str, ...],
                    has_velocity_limits: bool) -> None:
  """Fails fast, naming the key, the value and the allowed range."""
  check(cfg.stand_height > 0, "stand_height", cfg.stand_height, "> 0 m")
  humanoid.check_config(cfg, ("stand_height", cfg.stand_height))
  check_motions(cfg)
  check_tracking_termination(cfg)
  check_observations(cfg)
  check_reward(cfg, joint_names, has_velocity_limits)


def oli_config() -> ml_collections.ConfigDict:
  from robots.oli import constants
  return base_config("oli", 0.01, float(constants.STAND_BASE_HEIGHT))


def g1_config() -> ml_collections.ConfigDict:
  from robots.g1 import constants
  return base_config("g1", 0.02, float(constants.STAND_BASE_HEIGHT))
