"""The motion clip: one robot's reference trajectory at a fixed rate, and its npz file.

The file keeps BeyondMimic's keys (`fps`, `joint_pos`, `joint_vel`, `body_pos_w`,
`body_quat_w` w-first, `body_lin_vel_w`, `body_ang_vel_w`, `joint_names`, `body_names`),
so a clip written for BeyondMimic loads here and ours load there. It adds the root pose
(`root_pos_w`, `root_quat_w`; body 0 is the root, as in BeyondMimic) and `meta`, a JSON
string with the robot, the source and the retargeting fit. Every array is float32.

A compact file (`save_clip(..., compact=True)`, used by the shipped libraries) keeps only
the kinematic state: `fps`, `joint_names`, `joint_pos`, the root pose and `meta`. Bodies
and velocities are a deterministic function of it (the robot's forward kinematics and
finite differences), so `load_clip` rebuilds them; the file is about a tenth of the size.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
from typing import Any

import numpy as np

QUAT_NORM_TOL = 1e-3   # |‖q‖ - 1| above this is not a rotation


class MotionError(ValueError):
  """A clip or motion file that cannot be used: the message names the clip, the field,
  the frame and what is allowed."""


@dataclasses.dataclass(frozen=True)
class MotionClip:
  """A robot's motion, frame by frame at `fps`.

  Joints are in the robot's deploy order (`robots.<name>.SPEC.joint_names`); bodies are
  the model's bodies without the world, body 0 the floating root. Velocities are in the
  world frame.
  """

  fps: float
  joint_names: tuple[str, ...]
  joint_pos: np.ndarray        # [T, J] rad
  joint_vel: np.ndarray        # [T, J] rad/s
  body_names: tuple[str, ...]
  body_pos_w: np.ndarray       # [T, B, 3] m
  body_quat_w: np.ndarray      # [T, B, 4] w, x, y, z
  body_lin_vel_w: np.ndarray   # [T, B, 3] m/s
  body_ang_vel_w: np.ndarray   # [T, B, 3] rad/s
  meta: dict[str, Any] = dataclasses.field(default_factory=dict)

  @property
  def name(self) -> str:
    return str(self.meta.get("name", "clip"))

  @property
  def num_frames(self) -> int:
    return int(self.joint_pos.shape[0])

  @property
  def duration(self) -> float:
    """Seconds from the first frame to the last."""
    return (self.num_frames - 1) / self.fps

  @property
  def root_pos_w(self) -> np.ndarray:
    return self.body_pos_w[:, 0]

  @property
  def root_quat_w(self) -> np.ndarray:
    return self.body_quat_w[:, 0]

  def body_index(self, name: str) -> int:
    if name not in self.body_names:
      raise MotionError(f"clip {self.name!r}: body {name!r} is not in its body_names "
                        f"{list(self.body_names)}")
    return self.body_names.index(name)

  def replace(self, **changes) -> "MotionClip":
    return dataclasses.replace(self, **changes)


_ARRAYS = ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w",
           "body_ang_vel_w")


def save_clip(clip: MotionClip, path: str | os.PathLike, compact: bool = False) -> pathlib.Path:
  """Writes `clip` as a compressed npz (float32) and returns the path; `compact` keeps
  the kinematic state only (see the module docstring)."""
  path = pathlib.Path(path)
  if path.suffix != ".npz":
    raise MotionError(f"save_clip: {str(path)!r} must end in .npz")
  if compact and "robot" not in clip.meta:
    raise MotionError(f"save_clip: clip {clip.name!r} has no meta 'robot'; a compact "
                      "file needs it to rebuild its bodies")
  path.parent.mkdir(parents=True, exist_ok=True)
  arrays = {k: np.asarray(getattr(clip, k), np.float32)
            for k in (("joint_pos",) if compact else _ARRAYS)}
  names = {} if compact else {"body_names": np.array(clip.body_names)}
  np.savez_compressed(
      path, fps=np.array([clip.fps], np.float32), **arrays, **names,
      joint_names=np.array(clip.joint_names),
      root_pos_w=np.asarray(clip.root_pos_w, np.float32),
      root_quat_w=np.asarray(clip.root_quat_w, np.float32),
      meta=np.array(json.dumps(clip.meta, sort_keys=True)))
  return path


def _expand_compact(arrays: dict[str, np.ndarray], name: str) -> dict[str, np.ndarray]:
  """The full arrays of a compact file, by the robot's forward kinematics."""
  from envs.motions.kinematics import kinematics  # kinematics imports this module

  meta = json.loads(str(arrays["meta"])) if "meta" in arrays else {}
  if "robot" not in meta:
    raise MotionError(f"clip {name!r}: a compact file (no 'body_pos_w') needs meta "
                      "'robot' to rebuild its bodies")
  kin = kinematics(meta["robot"])
  names = tuple(str(n) for n in arrays.get("joint_names", ()))
  if names != kin.joint_names:
    raise MotionError(f"clip {name!r}: field 'joint_names' is {list(names)}; allowed: the "
                      f"joints of {meta['robot']!r} in deploy order {list(kin.joint_names)}")
  fps = float(np.asarray(arrays["fps"]).reshape(-1)[0])
  clip = kin.make_clip(fps, arrays["root_pos_w"].astype(np.float64),
                       arrays["root_quat_w"].astype(np.float64),
                       arrays["joint_pos"].astype(np.float64), meta)
  full = {k: getattr(clip, k) for k in _ARRAYS}
  return {**arrays, **full, "body_names": np.array(clip.body_names)}


def read_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
  """The arrays of a clip file, with a clear error for a missing or unreadable file."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise MotionError(f"motion file {str(path)!r} does not exist")
  try:
    with np.load(path, allow_pickle=False) as data:
      return {k: data[k] for k in data.files}
  except (OSError, ValueError) as e:
    raise MotionError(f"motion file {str(path)!r} is not a readable npz: {e}") from e


def clip_from_arrays(arrays: dict[str, np.ndarray], name: str) -> MotionClip:
  """A MotionClip from npz arrays in our layout or BeyondMimic's.

  BeyondMimic's files may lack `joint_names`, `body_names` and `meta`; they then load
  with empty names, which `validate` rejects for a robot until an importer fills them.
  """
  missing = [k for k in ("fps", *_ARRAYS) if k not in arrays]
  if missing:
    raise MotionError(f"clip {name!r}: missing keys {missing}; a clip file holds "
                      f"{['fps', *_ARRAYS]} (BeyondMimic's layout)")
  fps = np.asarray(arrays["fps"], np.float64).reshape(-1)
  if fps.size != 1 or not np.isfinite(fps[0]) or fps[0] <= 0:
    raise MotionError(f"clip {name!r}: field 'fps' is {arrays['fps']!r}; allowed: one "
                      "positive number (frames per second)")
  meta = json.loads(str(arrays["meta"])) if "meta" in arrays else {}
  meta.setdefault("name", name)
  names = lambda key: tuple(str(n) for n in arrays[key]) if key in arrays else ()
  return MotionClip(
      fps=float(fps[0]), joint_names=names("joint_names"), body_names=names("body_names"),
      meta=meta, **{k: np.asarray(arrays[k], np.float32) for k in _ARRAYS})


def load_clip(path: str | os.PathLike) -> MotionClip:
  """Reads a clip file (ours or BeyondMimic's) and checks its shapes and values."""
  path = pathlib.Path(path)
  arrays = read_npz(path)
  if "body_pos_w" not in arrays and {"root_pos_w", "root_quat_w", "joint_pos"} <= set(arrays):
    arrays = _expand_compact(arrays, path.stem)
  clip = clip_from_arrays(arrays, name=path.stem)
  check_arrays(clip)
  return clip


def check_arrays(clip: MotionClip) -> None:
  """Shapes agree, values are finite, quaternions are unit: the checks that need no
  robot. Fails naming the clip, the field and the first bad frame."""
  t = clip.num_frames
  if clip.joint_pos.ndim != 2 or t < 2:
    raise MotionError(f"clip {clip.name!r}: field 'joint_pos' has shape "
                      f"{clip.joint_pos.shape}; allowed: [T, J] with T >= 2 frames")
  j, b = clip.joint_pos.shape[1], clip.body_pos_w.shape[1] if clip.body_pos_w.ndim == 3 else -1
  expected = {"joint_vel": (t, j), "body_pos_w": (t, b, 3), "body_quat_w": (t, b, 4),
              "body_lin_vel_w": (t, b, 3), "body_ang_vel_w": (t, b, 3)}
  for key, shape in expected.items():
    if b < 1 or getattr(clip, key).shape != shape:
      raise MotionError(f"clip {clip.name!r}: field {key!r} has shape "
                        f"{getattr(clip, key).shape}; expected {shape} (T frames, "
                        "J joints, B >= 1 bodies)")
  for key, names, n in (("joint_names", clip.joint_names, j), ("body_names", clip.body_names, b)):
    if names and len(names) != n:
      raise MotionError(f"clip {clip.name!r}: field {key!r} has {len(names)} names for "
                        f"{n} columns")
  for key in _ARRAYS:
    bad = ~np.isfinite(getattr(clip, key))
    if bad.any():
      frame = int(np.argwhere(bad)[0][0])
      raise MotionError(f"clip {clip.name!r}: field {key!r} frame {frame}: non-finite "
                        "value; allowed: finite numbers")
  norm_error = np.abs(np.linalg.norm(clip.body_quat_w, axis=-1) - 1.0)
  if (norm_error > QUAT_NORM_TOL).any():
    frame, body = (int(i) for i in np.argwhere(norm_error > QUAT_NORM_TOL)[0])
    raise MotionError(
        f"clip {clip.name!r}: field 'body_quat_w' frame {frame} body {body}: norm "
        f"{np.linalg.norm(clip.body_quat_w[frame, body]):.4f}; allowed: unit quaternions "
        f"(w, x, y, z) within {QUAT_NORM_TOL}")
