"""BVH motion capture as human keypoints (`HumanMotion`) for retargeting, read with
`bvhio` and a joint-mapping table (CMU and LAFAN1 naming by default)."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import warnings
from typing import Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from envs.motions.clip import MotionError
from envs.motions.human import ORIENTED, HumanMotion
from envs.motions.importers import _existing
from envs.motions.kinematics import quats

_SIDES = ("left", "right")

# keypoint -> BVH joint names tried in turn: the CMU (cgspeed) and LAFAN1 skeletons, and
# common variants. A name matches with or without a "namespace:" prefix (Mixamo's).
DEFAULT_BVH_JOINTS: dict[str, tuple[str, ...]] = {
    "pelvis": ("Hips", "Pelvis", "Root"),
    "torso": ("Spine1", "Spine2", "Chest", "Spine"),
    "head": ("Head", "Neck1", "Neck"),
    **{f"{s}_{k}": tuple(f"{s.capitalize()}{n}" for n in names)
       for s in _SIDES for k, names in (
           ("hip", ("UpLeg", "UpperLeg", "Thigh", "Hip")),
           ("knee", ("Leg", "LowerLeg", "Shin", "Knee")),
           ("foot", ("Foot", "Ankle")),
           ("shoulder", ("Arm", "UpperArm", "Shoulder")),
           ("elbow", ("ForeArm", "LowerArm", "Elbow")),
           ("hand", ("Hand", "Wrist")))},
}
BVH_UP_AXES = {"y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
LEG_LENGTH_RANGE = (0.3, 1.5)   # m, hip to foot of a person: outside it the scale is wrong


@dataclasses.dataclass(frozen=True)
class BvhTrack:
  """One BVH joint: its parent, its zero-pose offset and its local motion, in the file's
  units and axes."""

  parent: str | None
  offset: np.ndarray      # [3]
  position: np.ndarray    # [T, 3] (the offset, or the joint's position channels)
  rotation: Rotation      # [T]


def read_bvh_tracks(path: pathlib.Path) -> tuple[dict[str, BvhTrack], float]:
  """The joints of a BVH file, parents before children, and its frame time (s). bvhio
  parses the file and turns each joint's Euler channels (in their order) into
  quaternions."""
  with warnings.catch_warnings():   # bvhio imports PyGLM by its deprecated name
    warnings.simplefilter("ignore", PendingDeprecationWarning)
    import bvhio
  try:
    container = bvhio.readAsBvh(str(path))
  except (SyntaxError, ValueError, IndexError) as e:
    raise MotionError(f"{str(path)!r} is not a readable BVH file: {e}") from e
  count = container.FrameCount
  if count is None or count < 2:
    raise MotionError(f"{str(path)!r}: {count} frames; allowed: at least 2")
  if not container.FrameTime > 0:
    raise MotionError(f"{str(path)!r}: Frame Time {container.FrameTime}; allowed: > 0 s")
  tracks: dict[str, BvhTrack] = {}
  stack = [(container.Root, None)]
  while stack:
    joint, parent = stack.pop()
    keys = joint.Keyframes
    if len(keys) != count:
      raise MotionError(f"{str(path)!r}: joint {joint.Name!r} has {len(keys)} frames of "
                        f"motion; the header says {count}")
    wxyz = np.array([[k.Rotation.w, k.Rotation.x, k.Rotation.y, k.Rotation.z] for k in keys])
    tracks[joint.Name] = BvhTrack(
        parent, np.array(joint.Offset.to_list(), np.float64),
        np.array([k.Position.to_list() for k in keys], np.float64),
        Rotation.from_quat(wxyz, scalar_first=True))
    stack.extend((child, joint.Name) for child in reversed(joint.Children))
  return tracks, float(container.FrameTime)


def _world(parents: dict[str, str | None], local_pos: dict[str, np.ndarray],
           local_rot: dict[str, Rotation]) -> tuple[dict[str, np.ndarray], dict[str, Rotation]]:
  """World positions and rotations of joints given parents-first."""
  pos, rot = {}, {}
  for name, parent in parents.items():
    if parent is None:
      pos[name], rot[name] = local_pos[name], local_rot[name]
    else:
      pos[name] = pos[parent] + rot[parent].apply(local_pos[name])
      rot[name] = rot[parent] * local_rot[name]
  return pos, rot


def _resolve_joints(names: Sequence[str], mapping: Mapping[str, str] | None,
                    where: str) -> dict[str, str]:
  """keypoint -> BVH joint name, from `mapping` first, then the default table."""
  mapping = dict(mapping or {})
  unknown = sorted(set(mapping) - set(DEFAULT_BVH_JOINTS))
  if unknown:
    raise MotionError(f"{where}: mapping keys {unknown} are not keypoints; allowed: "
                      f"{list(DEFAULT_BVH_JOINTS)}")
  bare = {n.rsplit(":", 1)[-1]: n for n in names}
  out, missing = {}, []
  for key, candidates in DEFAULT_BVH_JOINTS.items():
    if key in mapping:
      if mapping[key] not in names:
        raise MotionError(f"{where}: mapping {key!r} -> {mapping[key]!r}: no such joint; "
                          f"the file's joints are {list(names)}")
      out[key] = mapping[key]
      continue
    found = next((bare[c] for c in candidates if c in bare), None)
    if found is None:
      missing.append(key)
    else:
      out[key] = found
  if missing:
    tried = {k: list(DEFAULT_BVH_JOINTS[k]) for k in missing}
    raise MotionError(f"{where}: no joint for keypoints {missing} (tried {tried}); the "
                      f"file's joints are {list(names)}: pass mapping={{keypoint: joint}}")
  return out


def load_bvh(path: str | os.PathLike, mapping: Mapping[str, str] | None = None,
             scale: float = 0.01, up: str = "y", rest_frame: int | None = None,
             loop: bool = False) -> HumanMotion:
  """A BVH motion-capture file as keypoints for retargeting.

  `mapping` names the BVH joint of a keypoint where the default table (CMU and LAFAN1
  naming) does not find it; `scale` turns the file's units into metres (the default
  reads centimetres); `up` is the file's up axis ("y" or "z"). Orientations of the pelvis, torso, head and
  feet are world rotations that are the identity in the rest pose: the BVH's zero pose
  (every channel 0: the skeleton's T-pose), or frame `rest_frame` for files whose zero
  pose is not an upright stance. The world is turned so that in the rest pose the
  person faces +x (the left hip on +y) with z up, as the robots stand in theirs.
  """
  path = _existing(path, "BVH motion file")
  where = str(path)
  if up not in BVH_UP_AXES:
    raise MotionError(f"{where}: up={up!r}; allowed: {sorted(BVH_UP_AXES)}")
  if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
    raise MotionError(f"{where}: scale={scale!r}; allowed: a positive factor from the "
                      "file's units to metres")
  tracks, frame_time = read_bvh_tracks(path)
  count = next(iter(tracks.values())).position.shape[0]
  joints = _resolve_joints(list(tracks), mapping, where)
  parents = {n: t.parent for n, t in tracks.items()}
  pos, rot = _world(parents, {n: t.position for n, t in tracks.items()},
                    {n: t.rotation for n, t in tracks.items()})
  if rest_frame is None:
    rest_pos, rest_rot = _world(parents, {n: t.offset[None] for n, t in tracks.items()},
                                {n: Rotation.identity(1) for n in tracks})
  elif isinstance(rest_frame, (int, np.integer)) and 0 <= rest_frame < count:
    rest_pos = {n: p[rest_frame:rest_frame + 1] for n, p in pos.items()}
    rest_rot = {n: r[rest_frame:rest_frame + 1] for n, r in rot.items()}
  else:
    raise MotionError(f"{where}: rest_frame={rest_frame!r}; allowed: None (the zero "
                      f"pose) or a frame 0..{count - 1}")
  up_axis = BVH_UP_AXES[up]
  left = rest_pos[joints["left_hip"]][0] - rest_pos[joints["right_hip"]][0]
  left = left - up_axis * (left @ up_axis)
  if np.linalg.norm(left) < 1e-9:
    raise MotionError(f"{where}: the hips {joints['left_hip']!r} and "
                      f"{joints['right_hip']!r} coincide across the up axis in the rest "
                      "pose; the facing direction is unknown")
  left /= np.linalg.norm(left)
  # rows: the world's x (forward), y (left) and z (up) in the file's axes
  to_world = Rotation.from_matrix(np.stack([np.cross(left, up_axis), left, up_axis]))
  leg = scale * sum(
      np.linalg.norm(rest_pos[joints[f"left_{a}"]][0] - rest_pos[joints[f"left_{b}"]][0])
      for a, b in (("hip", "knee"), ("knee", "foot")))
  if not LEG_LENGTH_RANGE[0] <= leg <= LEG_LENGTH_RANGE[1]:
    raise MotionError(f"{where}: with scale={scale} the leg (hip to foot) is {leg:.3f} m "
                      f"long; allowed: {LEG_LENGTH_RANGE[0]}..{LEG_LENGTH_RANGE[1]} m for a "
                      "person: set scale to the file's unit in metres (0.01 for cm, "
                      "0.0254 for inches, 1 for m)")
  positions = {k: scale * to_world.apply(pos[j]) for k, j in joints.items()}
  orientations = {
      k: quats(to_world * rot[joints[k]] * rest_rot[joints[k]].inv() * to_world.inv())
      for k in ORIENTED}
  return HumanMotion(name=path.stem, times=np.arange(count) * frame_time,
                     positions=positions, orientations=orientations, loop=loop,
                     source=path.name)
