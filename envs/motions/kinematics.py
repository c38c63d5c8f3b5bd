"""A robot's kinematics for motion clips: root pose and joints in, MuJoCo forward
kinematics out, velocities by finite differences.

Every clip is rebuilt from its kinematic state (root position, root quaternion, joint
positions) through `RobotKinematics.make_clip`, so body poses always agree with the
robot model the task simulates.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

import robots
from robots.common import joint_qpos_indices
from envs.motions.clip import MotionClip, MotionError


def rotations(quat_wxyz: np.ndarray) -> Rotation:
  return Rotation.from_quat(np.asarray(quat_wxyz, np.float64).reshape(-1, 4), scalar_first=True)


def heading(quat_wxyz: np.ndarray) -> np.ndarray:
  """[N] yaw angles (rad) of w-first quaternions: where each body's x axis points in the
  ground plane."""
  x_axis = rotations(quat_wxyz).apply([1.0, 0.0, 0.0])
  return np.arctan2(x_axis[:, 1], x_axis[:, 0])


def quats(rot: Rotation) -> np.ndarray:
  """w-first unit quaternions with w >= 0 (one sign per rotation)."""
  q = rot.as_quat(scalar_first=True).reshape(-1, 4)
  return np.where(q[:, :1] < 0, -q, q)


def linear_velocity(pos: np.ndarray, dt: float) -> np.ndarray:
  """d pos / dt along axis 0: central differences inside, one-sided at the ends."""
  return np.gradient(np.asarray(pos, np.float64), dt, axis=0)


def angular_velocity(quat_wxyz: np.ndarray, dt: float) -> np.ndarray:
  """World-frame angular velocity of quaternion tracks [T, ..., 4]: the rotation vector
  from frame t-1 to t+1 over 2 dt inside, one-sided at the ends."""
  q = np.asarray(quat_wxyz, np.float64)
  t, rest = q.shape[0], q.shape[1:-1]
  rot = rotations(q).as_quat(scalar_first=True).reshape(t, -1, 4)
  before = np.concatenate([rot[:1], rot[:-1]])
  after = np.concatenate([rot[1:], rot[-1:]])
  steps = np.full(t, 2.0 * dt)
  steps[0] = steps[-1] = dt
  delta = rotations(after.reshape(-1, 4)) * rotations(before.reshape(-1, 4)).inv()
  omega = delta.as_rotvec().reshape(t, -1, 3) / steps[:, None, None]
  return omega.reshape(t, *rest, 3)


@dataclasses.dataclass(frozen=True)
class Poses:
  body_pos: np.ndarray   # [T, B, 3], bodies without the world
  body_quat: np.ndarray  # [T, B, 4]
  geom_pos: np.ndarray   # [T, G, 3]
  geom_mat: np.ndarray   # [T, G, 3, 3]


class RobotKinematics:
  """Forward kinematics of one robot of `robots.NAMES` on its MuJoCo model."""

  def __init__(self, robot: str):
    module = robots.get(robot)
    self.robot = robot
    self.spec = module.SPEC
    self.constants = module.constants
    self.model = module.load_model()
    self.data = mujoco.MjData(self.model)
    m = self.model
    self.joint_names = tuple(self.spec.joint_names)
    self.qpos_index = joint_qpos_indices(m, self.spec)
    joint_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
    self.joint_range = np.asarray(m.jnt_range[joint_ids], np.float64)
    free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1:
      raise MotionError(f"robot {robot!r}: expected one free joint, found {len(free)}")
    self.root_qpos = int(m.jnt_qposadr[free[0]])
    self.body_names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
                            for b in range(1, m.nbody))
    if self.body_names[0] != self.spec.root_body:
      raise MotionError(f"robot {robot!r}: body 0 is {self.body_names[0]!r}, not the "
                        f"root {self.spec.root_body!r}")
    self.control_dt = float(self.constants.POLICY_DT)
    self.keypoint_bodies = dict(self.constants.KEYPOINT_BODIES)
    self.sole_geoms = tuple(
        np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in side])
        for side in self.constants.SOLE_GEOMS)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, self.constants.FLOOR_GEOM)
    self.body_geoms = np.array([g for g in range(m.ngeom) if g != floor])

  @functools.cached_property
  def default_qpos(self) -> np.ndarray:
    """The stand pose: default joint angles, root at its stand height."""
    q = np.array(self.model.qpos0, np.float64)
    key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, self.spec.stand_keyframe)
    if key >= 0:
      q = np.array(self.model.key_qpos[key], np.float64)
    return q

  def body_id(self, name: str) -> int:
    """Index into `body_names` (and into a clip's bodies)."""
    if name not in self.body_names:
      raise MotionError(f"robot {self.robot!r} has no body {name!r}")
    return self.body_names.index(name)

  def qpos(self, root_pos: np.ndarray, root_quat: np.ndarray,
           joint_pos: np.ndarray) -> np.ndarray:
    """[T, nq] generalized positions from root pose [T, 3], [T, 4] and joints [T, J]."""
    t = joint_pos.shape[0]
    q = np.tile(self.default_qpos, (t, 1))
    q[:, self.root_qpos:self.root_qpos + 3] = root_pos
    q[:, self.root_qpos + 3:self.root_qpos + 7] = root_quat
    q[:, self.qpos_index] = joint_pos
    return q

  def split_qpos(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = self.root_qpos
    return qpos[:, r:r + 3], qpos[:, r + 3:r + 7], qpos[:, self.qpos_index]

  def forward(self, qpos: np.ndarray) -> Poses:
    """Body and geom poses of every frame of `qpos` [T, nq] (MuJoCo mj_kinematics)."""
    m, d = self.model, self.data
    t = qpos.shape[0]
    out = Poses(np.empty((t, m.nbody - 1, 3)), np.empty((t, m.nbody - 1, 4)),
                np.empty((t, m.ngeom, 3)), np.empty((t, m.ngeom, 3, 3)))
    for i in range(t):
      d.qpos[:] = qpos[i]
      mujoco.mj_kinematics(m, d)
      out.body_pos[i] = d.xpos[1:]
      out.body_quat[i] = d.xquat[1:]
      out.geom_pos[i] = d.geom_xpos
      out.geom_mat[i] = d.geom_xmat.reshape(-1, 3, 3)
    return out

  def lowest_points(self, poses: Poses, geoms: np.ndarray) -> np.ndarray:
    """[T] height of the lowest point of `geoms` per frame: exact for spheres, capsules
    and boxes, the geom's bounding box otherwise."""
    m = self.model
    lows = []
    for g in geoms:
      pos, mat, size = poses.geom_pos[:, g], poses.geom_mat[:, g], m.geom_size[g]
      kind = m.geom_type[g]
      if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        low = pos[:, 2] - size[0]
      elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        low = pos[:, 2] - np.abs(mat[:, 2, 2]) * size[1] - size[0]
      else:
        center, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
          center, half = np.zeros(3), size
        # lowest corner: centre's height minus the half-extents projected on world z
        low = (pos[:, 2] + mat[:, 2] @ center - np.abs(mat[:, 2]) @ half)
      lows.append(low)
    return np.min(np.stack(lows, axis=1), axis=1)

  def sole_heights(self, poses: Poses) -> np.ndarray:
    """[T, 2] height of each foot's lowest sole point (left, right)."""
    return np.stack([self.lowest_points(poses, g) for g in self.sole_geoms], axis=1)

  def lowest_body_point(self, poses: Poses) -> np.ndarray:
    """[T] lowest point of any of the robot's geoms."""
    return self.lowest_points(poses, self.body_geoms)

  def make_clip(self, fps: float, root_pos: np.ndarray, root_quat: np.ndarray,
                joint_pos: np.ndarray, meta: dict[str, Any]) -> MotionClip:
    """A full clip (bodies by FK, velocities by finite differences) from its
    kinematic state sampled at `fps`."""
    root_quat = quats(rotations(root_quat))
    joint_pos = np.asarray(joint_pos, np.float64)
    poses = self.forward(self.qpos(root_pos, root_quat, joint_pos))
    dt = 1.0 / fps
    return MotionClip(
        fps=float(fps), joint_names=self.joint_names, body_names=self.body_names,
        joint_pos=joint_pos.astype(np.float32),
        joint_vel=linear_velocity(joint_pos, dt).astype(np.float32),
        body_pos_w=poses.body_pos.astype(np.float32),
        body_quat_w=poses.body_quat.astype(np.float32),
        body_lin_vel_w=linear_velocity(poses.body_pos, dt).astype(np.float32),
        body_ang_vel_w=angular_velocity(poses.body_quat, dt).astype(np.float32),
        meta={**meta, "robot": self.robot})

  def clip_qpos(self, clip: MotionClip) -> np.ndarray:
    """[T, nq] of a clip of this robot (its root pose and joints)."""
    return self.qpos(clip.root_pos_w.astype(np.float64), clip.root_quat_w.astype(np.float64),
                     clip.joint_pos.astype(np.float64))


@functools.lru_cache(maxsize=None)
def kinematics(robot: str) -> RobotKinematics:
  """One RobotKinematics per robot and process (loading a model takes a moment)."""
  return RobotKinematics(robot)
