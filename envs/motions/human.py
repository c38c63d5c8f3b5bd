"""Human motion as keypoints, and the DeepMimic motion-file reader that produces it.

A `HumanMotion` is what retargeting consumes: world positions (z up, metres) of the
keypoints named in the robots' `KEYPOINT_BODIES`, and world orientations of the pelvis,
torso, head and feet, at each key frame's time.

DeepMimic's files (shipped with the `pybullet` wheel under
`pybullet_data/data/motions/`; data from the CMU and SFU motion-capture databases) hold,
per key frame, its duration, the root position, the root rotation (w, x, y, z) and one
local rotation per joint (a quaternion, or one angle for knees and elbows), y up. The
skeleton is DeepMimic's humanoid: its joint offsets below are the humanoid URDF's at
the scale the clips use (a quarter of the URDF's numbers).
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib

import numpy as np
from scipy.spatial.transform import Rotation

from envs.motions.clip import MotionError
from envs.motions.kinematics import quats

ORIENTED = ("pelvis", "torso", "head", "left_foot", "right_foot")


@dataclasses.dataclass(frozen=True)
class HumanMotion:
  name: str
  times: np.ndarray                      # [T] s, increasing
  positions: dict[str, np.ndarray]       # keypoint -> [T, 3], z up
  orientations: dict[str, np.ndarray]    # ORIENTED -> [T, 4] w-first, world frame
  loop: bool
  source: str

  @property
  def num_frames(self) -> int:
    return int(self.times.shape[0])


# DeepMimic humanoid, y up, x forward, z to the right: (joint, parent, offset [m],
# columns of the joint's rotation in a frame, revolute?). Left joints mirror z.
_SKELETON = (
    ("chest", "root", (0.0, 0.236151, 0.0), slice(8, 12), False),
    ("neck", "chest", (0.0, 0.223894, 0.0), slice(12, 16), False),
    ("right_hip", "root", (0.0, 0.0, 0.084887), slice(16, 20), False),
    ("right_knee", "right_hip", (0.0, -0.421546, 0.0), 20, True),
    ("right_ankle", "right_knee", (0.0, -0.409870, 0.0), slice(21, 25), False),
    ("right_shoulder", "chest", (-0.02405, 0.2435, 0.18311), slice(25, 29), False),
    ("right_elbow", "right_shoulder", (0.0, -0.274788, 0.0), 29, True),
    ("right_wrist", "right_elbow", (0.0, -0.258947, 0.0), None, False),
    ("left_hip", "root", (0.0, 0.0, -0.084887), slice(30, 34), False),
    ("left_knee", "left_hip", (0.0, -0.421546, 0.0), 34, True),
    ("left_ankle", "left_knee", (0.0, -0.409870, 0.0), slice(35, 39), False),
    ("left_shoulder", "chest", (-0.02405, 0.2435, -0.18311), slice(39, 43), False),
    ("left_elbow", "left_shoulder", (0.0, -0.274788, 0.0), 43, True),
    ("left_wrist", "left_elbow", (0.0, -0.258947, 0.0), None, False),
)
_FRAME_WIDTH = 44
# keypoint name (robots' KEYPOINT_BODIES) -> DeepMimic joint
_KEYPOINTS = {
    "pelvis": "root", "torso": "chest", "head": "neck",
    **{f"{s}_{k}": f"{s}_{j}" for s in ("left", "right")
       for k, j in (("hip", "hip"), ("knee", "knee"), ("foot", "ankle"),
                    ("shoulder", "shoulder"), ("elbow", "elbow"), ("hand", "wrist"))},
}
_ORIENTATION_OF = {"pelvis": "root", "torso": "chest", "head": "neck",
                   "left_foot": "left_ankle", "right_foot": "right_ankle"}
# y up -> z up: x stays forward, the old y becomes z, the old z (right) becomes -y.
_Y_UP_TO_Z_UP = Rotation.from_euler("x", 90, degrees=True)


def _wxyz(columns: np.ndarray) -> Rotation:
  return Rotation.from_quat(columns, scalar_first=True)


def load_deepmimic(path: str | os.PathLike) -> HumanMotion:
  """Reads one DeepMimic motion file (JSON with "Loop" and "Frames")."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise MotionError(f"DeepMimic motion file {str(path)!r} does not exist")
  return parse_deepmimic(path.read_text(), path.name)


def parse_deepmimic(text: str, path: str) -> HumanMotion:
  """A DeepMimic motion file's text as keypoints; `path` names it in errors and meta."""
  try:
    doc = json.loads(text)
    frames = np.asarray(doc["Frames"], np.float64)
  except (ValueError, KeyError, TypeError) as e:
    raise MotionError(f"{path!r} is not a DeepMimic motion file (JSON with a "
                      f"'Frames' list of {_FRAME_WIDTH}-number frames): {e}") from e
  if frames.ndim != 2 or frames.shape[1] != _FRAME_WIDTH or frames.shape[0] < 2:
    raise MotionError(f"{path!r}: 'Frames' has shape {frames.shape}; expected at "
                      f"least 2 frames of {_FRAME_WIDTH} numbers (the humanoid layout)")
  bad = ~np.isfinite(frames)
  if bad.any():
    raise MotionError(f"{path!r}: frame {int(np.argwhere(bad)[0][0])} has a "
                      "non-finite value")
  durations = frames[:-1, 0]
  if np.any(durations <= 0):
    raise MotionError(f"{path!r}: frame {int(np.argmax(durations <= 0))} has "
                      f"duration {durations[np.argmax(durations <= 0)]}; allowed: > 0 s")
  times = np.r_[0.0, np.cumsum(durations)]
  pos = {"root": frames[:, 1:4]}
  rot = {"root": _wxyz(frames[:, 4:8])}
  for joint, parent, offset, cols, revolute in _SKELETON:
    pos[joint] = pos[parent] + rot[parent].apply(offset)
    if cols is None:
      local = Rotation.identity(len(frames))
    elif revolute:
      local = Rotation.from_rotvec(np.outer(frames[:, cols], [0.0, 0.0, 1.0]))
    else:
      local = _wxyz(frames[:, cols])
    rot[joint] = rot[parent] * local
  positions = {k: _Y_UP_TO_Z_UP.apply(pos[j]) for k, j in _KEYPOINTS.items()}
  orientations = {k: quats(_Y_UP_TO_Z_UP * rot[j] * _Y_UP_TO_Z_UP.inv())
                  for k, j in _ORIENTATION_OF.items()}
  loop = str(doc.get("Loop", "none")).lower() == "wrap"
  return HumanMotion(name=pathlib.PurePath(path).stem, times=times, positions=positions,
                     orientations=orientations, loop=loop, source=path)
