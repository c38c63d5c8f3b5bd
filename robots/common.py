"""What every robot model of pvp_jax publishes, so environments read numbers from one
place instead of repeating them."""

from __future__ import annotations

import dataclasses
import pathlib

import mujoco
import numpy as np


@dataclasses.dataclass(frozen=True)
class RobotSpec:
  """Constants of one robot; all per-joint arrays are in `joint_names` order, which is
  the vendor's deploy order and the order of the model's actuators."""

  name: str
  xml_path: pathlib.Path          # scene MJCF: robot + flat floor
  joint_names: tuple[str, ...]
  default_joint_pos: np.ndarray   # rad
  kp: np.ndarray                  # N m / rad
  kd: np.ndarray                  # N m s / rad
  torque_limit: np.ndarray        # N m, symmetric
  action_scale: np.ndarray        # rad per unit action
  root_body: str                  # the free-floating pelvis
  feet_bodies: tuple[str, str]    # left, right
  hand_bodies: tuple[str, str]    # left, right
  imu_site: str
  gyro_sensor: str
  accelerometer_sensor: str
  orientation_sensor: str         # framequat of the IMU site in the world frame
  foot_contact_sensors: tuple[str, str]
  stand_keyframe: str = "stand"

  @property
  def num_joints(self) -> int:
    return len(self.joint_names)


def _joint_ids(model: mujoco.MjModel, spec: RobotSpec) -> list[int]:
  ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in spec.joint_names]
  missing = [n for n, i in zip(spec.joint_names, ids) if i < 0]
  if missing:
    raise KeyError(f"{spec.name}: joints {missing} are not in the model")
  return ids


def joint_qpos_indices(model: mujoco.MjModel, spec: RobotSpec) -> np.ndarray:
  """qpos addresses of the actuated joints in deploy order."""
  return np.asarray(model.jnt_qposadr[_joint_ids(model, spec)], dtype=np.int32)


def joint_dof_indices(model: mujoco.MjModel, spec: RobotSpec) -> np.ndarray:
  """qvel/dof addresses of the actuated joints in deploy order."""
  return np.asarray(model.jnt_dofadr[_joint_ids(model, spec)], dtype=np.int32)
