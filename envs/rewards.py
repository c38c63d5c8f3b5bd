"""Reward terms of the humanoid tasks (the paper's velocity and mimic reward tables).

Each term is a small pure function of explicit arrays that returns the UNWEIGHTED value;
the task multiplies it by its weight (and by ctrl_dt, envs/humanoid.py `_weigh`)
exactly once. Penalties return non-negative values and carry negative weights.
"""

from __future__ import annotations

import jax.numpy as jp

# Term names in the order of the paper's table, then `termination`, `feet_phase` and
# `feet_contact_phase` (not in the table; weight 0 by default); the config's
# `reward.scales` holds exactly these keys.
REWARD_TERMS = (
    "tracking_lin_vel",
    "tracking_ang_vel",
    "base_height",
    "lin_vel_z",
    "ang_vel_xy",
    "action_smoothness",
    "joint_vel",
    "joint_acc",
    "joint_deviation",
    "joint_power",
    "joint_torque",
    "joint_pos_limits",
    "joint_vel_limits",
    "termination",
    "feet_phase",
    "feet_contact_phase",
)


def tracking_lin_vel(lin_vel_body: jp.ndarray, command: jp.ndarray, sigma: float) -> jp.ndarray:
  """exp(-||v_xy - v_xy^cmd||^2 / (2 sigma^2)), body-frame planar velocity."""
  err = jp.sum(jp.square(lin_vel_body[:2] - command[:2]))
  return jp.exp(-err / (2.0 * sigma**2))


def tracking_ang_vel(ang_vel_body: jp.ndarray, command: jp.ndarray, sigma: float) -> jp.ndarray:
  """exp(-(w_z - w_z^cmd)^2 / (2 sigma^2))."""
  err = jp.square(ang_vel_body[2] - command[2])
  return jp.exp(-err / (2.0 * sigma**2))


def base_height(height: jp.ndarray, target: float) -> jp.ndarray:
  """(h - h*)^2. The paper's table prints weight +0.5 for this squared error, which
  would reward leaving the target height; it is a penalty here (default weight -0.5)."""
  return jp.square(height - target)


def lin_vel_z(lin_vel_body: jp.ndarray) -> jp.ndarray:
  """v_z^2 in the body frame."""
  return jp.square(lin_vel_body[2])


def ang_vel_xy(ang_vel_body: jp.ndarray) -> jp.ndarray:
  """||w_xy||^2 in the body frame."""
  return jp.sum(jp.square(ang_vel_body[:2]))


def action_smoothness(action: jp.ndarray, last_action: jp.ndarray,
                      last_last_action: jp.ndarray) -> jp.ndarray:
  """||a_t - 2 a_{t-1} + a_{t-2}||^2: the second difference of the actions. The paper's
  table prints "- a_{t-2}", which is not a difference operator (a constant action would
  be penalised by ||2a||^2); the standard "+" is used."""
  return jp.sum(jp.square(action - 2.0 * last_action + last_last_action))


def joint_vel(qvel: jp.ndarray) -> jp.ndarray:
  """||dq||^2."""
  return jp.sum(jp.square(qvel))


def joint_acc(qvel: jp.ndarray, last_qvel: jp.ndarray, dt: float) -> jp.ndarray:
  """||ddq||^2 with ddq the finite difference of joint velocities over one policy step
  (legged_gym's definition; MuJoCo's qacc of the last substep is noisier)."""
  return jp.sum(jp.square((qvel - last_qvel) / dt))


def joint_deviation(qpos: jp.ndarray, default_qpos: jp.ndarray,
                    mask: jp.ndarray) -> jp.ndarray:
  """sum_j |q_j - q_j^def| over the joints selected by `mask` (1/0 per joint)."""
  return jp.sum(mask * jp.abs(qpos - default_qpos))


def joint_power(torque: jp.ndarray, qvel: jp.ndarray) -> jp.ndarray:
  """|tau| . |dq| (mechanical power magnitude)."""
  return jp.sum(jp.abs(torque) * jp.abs(qvel))


def joint_torque(torque: jp.ndarray) -> jp.ndarray:
  """||tau||^2."""
  return jp.sum(jp.square(torque))


def joint_pos_limits(qpos: jp.ndarray, soft_lower: jp.ndarray,
                     soft_upper: jp.ndarray) -> jp.ndarray:
  """sum_j Delta_j: how far each joint is outside its soft limits (0 inside)."""
  below = jp.clip(soft_lower - qpos, 0.0, None)
  above = jp.clip(qpos - soft_upper, 0.0, None)
  return jp.sum(below + above)


def joint_vel_limits(qvel: jp.ndarray, soft_limit: jp.ndarray) -> jp.ndarray:
  """sum_j max(|dq_j| - soft limit_j, 0): the table's "sum_j dq_j" read as the excess
  over the (soft) velocity limits, as in legged_gym / Isaac Lab."""
  return jp.sum(jp.clip(jp.abs(qvel) - soft_limit, 0.0, None))


def termination(fall: jp.ndarray) -> jp.ndarray:
  """1 on the step that ends the episode by a fall. Without a cost on it, an exploring
  policy whose steps are net negative gains by falling early (Isaac Lab's velocity
  tasks weight it -200, MuJoCo Playground's G1 joystick -100, both times ctrl_dt)."""
  return fall.astype(jp.float32)


def swing_height(phase: jp.ndarray, height: float) -> jp.ndarray:
  """Target lift of a foot at its gait phase (in [0, 1)): a half-sine of amplitude
  `height` over the swing half [0, 0.5), 0 over the stance half."""
  return height * jp.clip(jp.sin(2.0 * jp.pi * phase), 0.0, None)


def feet_phase(feet_lift: jp.ndarray, feet_gait_phase: jp.ndarray, height: float,
               sigma: float, commanded: jp.ndarray) -> jp.ndarray:
  """exp(-sum_f (lift_f - swing_height(phase_f))^2 / (2 sigma^2)) while a motion is
  commanded, else 0: the feet step to the gait clock the policy observes (the gait term
  of the state). Lift is the foot's height above the ground minus its height in the
  stand pose. Without it nothing rewards the observed clock, and a policy can track
  slow commands by shuffling (MuJoCo Playground's G1 joystick weights its `feet_phase`
  term 1.0)."""
  err = jp.sum(jp.square(feet_lift - swing_height(feet_gait_phase, height)))
  return jp.where(commanded, jp.exp(-err / (2.0 * sigma**2)), 0.0)


def feet_contact_phase(feet_contact: jp.ndarray, feet_gait_phase: jp.ndarray,
                       commanded: jp.ndarray) -> jp.ndarray:
  """The share of feet whose ground contact agrees with the gait clock while a motion is
  commanded, else 0: in contact over the stance half [0.5, 1), off the ground over the
  swing half. A coarser signal than `feet_phase`, which pays only for a lift close to the
  swing's height: any step in time with the clock earns it (Unitree's G1 velocity task
  weighs its version 0.5)."""
  stance = feet_gait_phase >= 0.5
  agree = jp.mean((feet_contact == stance).astype(jp.float32))
  return jp.where(commanded, agree, 0.0)


# ---------------------------------------------------------------- motion imitation

def joint_pos_tracking(qpos: jp.ndarray, ref_qpos: jp.ndarray, sigma: float) -> jp.ndarray:
  """exp(-||q - q_ref||^2 / (2 sigma^2))."""
  return jp.exp(-jp.sum(jp.square(qpos - ref_qpos)) / (2.0 * sigma**2))


def feet_distance_tracking(distance: jp.ndarray, ref_distance: jp.ndarray,
                           sigma: float) -> jp.ndarray:
  """exp(-|d - d_ref|^2 / sigma), d the distance between the feet (the table's form:
  sigma in m^2)."""
  return jp.exp(-jp.square(distance - ref_distance) / sigma)


def waist_tracking(waist_qpos: jp.ndarray, ref_waist_qpos: jp.ndarray) -> jp.ndarray:
  """exp(-sum_i |delta_i - delta_i^ref|) over the waist's roll and pitch joints."""
  return jp.exp(-jp.sum(jp.abs(waist_qpos - ref_waist_qpos)))


def action_rate(action: jp.ndarray, last_action: jp.ndarray) -> jp.ndarray:
  """||a_t - a_{t-1}||^2."""
  return jp.sum(jp.square(action - last_action))


def joint_torque_limits(torque: jp.ndarray, soft_limit: jp.ndarray) -> jp.ndarray:
  """sum_j max(|tau_j| - soft limit_j, 0): the table's "sum_j tau_j" read as the excess
  over the (soft) torque limits, as the velocity limits are."""
  return jp.sum(jp.clip(jp.abs(torque) - soft_limit, 0.0, None))


# Optional motion-tracking terms beyond the paper's table (BeyondMimic's; weight 0 in the
# paper's config). The paper's terms track joints only, so nothing holds the root or the
# hands and feet to the reference's places.

def _yaw(quat_wxyz: jp.ndarray) -> jp.ndarray:
  w, x, y, z = quat_wxyz
  return jp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def anchor_pos_tracking(root_pos: jp.ndarray, ref_root_pos: jp.ndarray,
                        sigma: float) -> jp.ndarray:
  """exp(-||p_root - p_root^ref||^2 / sigma^2), world frame."""
  return jp.exp(-jp.sum(jp.square(root_pos - ref_root_pos)) / sigma**2)


def anchor_ori_tracking(root_quat: jp.ndarray, ref_root_quat: jp.ndarray,
                        sigma: float) -> jp.ndarray:
  """exp(-theta^2 / sigma^2), theta the angle (rad) of the rotation between the root's
  orientation and the reference's (w-first quaternions)."""
  cos_half = jp.clip(jp.abs(jp.dot(root_quat, ref_root_quat)), 0.0, 1.0)
  return jp.exp(-jp.square(2.0 * jp.arccos(cos_half)) / sigma**2)


def body_pos_tracking(body_pos: jp.ndarray, ref_body_pos: jp.ndarray, root_pos: jp.ndarray,
                      root_quat: jp.ndarray, ref_root_pos: jp.ndarray,
                      ref_root_quat: jp.ndarray, sigma: float) -> jp.ndarray:
  """exp(-mean_k ||p_k - p_k^ref'||^2 / sigma^2) over the keypoint bodies [K, 3], where
  the reference's bodies are moved so that its root stands where the robot's does (its
  ground position and heading; the reference's height): the pose relative to the root
  is tracked, not where the robot has drifted to."""
  turn = _yaw(root_quat) - _yaw(ref_root_quat)
  c, s = jp.cos(turn), jp.sin(turn)
  rot = jp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
  anchor = jp.array([root_pos[0], root_pos[1], ref_root_pos[2]])
  moved = (ref_body_pos - ref_root_pos) @ rot.T + anchor
  return jp.exp(-jp.mean(jp.sum(jp.square(body_pos - moved), axis=-1)) / sigma**2)
