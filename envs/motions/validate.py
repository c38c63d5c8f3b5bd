"""Checks that a clip fits the robot it is for, before a task samples from it.

Each failure names the clip, the field, the frame and what is allowed, so a bad file is
found where it enters, not as NaNs or a falling robot many iterations later.
"""

from __future__ import annotations

import numpy as np

from envs.motions.clip import MotionClip, MotionError, check_arrays
from envs.motions.kinematics import RobotKinematics

JOINT_LIMIT_TOL = 1e-3   # rad a joint may stand outside its range (float32 rounding)
FLOOR_TOL = 0.005        # m a sole may reach below z = 0


def validate(clip: MotionClip, kin: RobotKinematics, clip_to_limits: bool = False,
             floor_tolerance: float = FLOOR_TOL) -> MotionClip:
  """Returns `clip` if it is a valid clip of `kin`'s robot (with `clip_to_limits`, its
  joints clamped into their ranges and its bodies recomputed); raises MotionError."""
  check_arrays(clip)
  name = clip.name
  robot = clip.meta.get("robot")
  if robot is not None and robot != kin.robot:
    raise MotionError(f"clip {name!r}: meta robot is {robot!r}; this library is for "
                      f"{kin.robot!r}")
  if clip.joint_names != kin.joint_names:
    got = list(clip.joint_names) or f"no names ({clip.joint_pos.shape[1]} columns)"
    raise MotionError(f"clip {name!r}: field 'joint_names' is {got}; allowed: the "
                      f"{len(kin.joint_names)} joints of {kin.robot!r} in deploy order "
                      f"{list(kin.joint_names)} (importers reorder other layouts)")
  if clip.body_names != kin.body_names:
    raise MotionError(f"clip {name!r}: field 'body_names' does not match the bodies of "
                      f"{kin.robot!r} {list(kin.body_names)}; rebuild the clip with "
                      "`python -m envs.motions import`")
  lo, hi = kin.joint_range[:, 0], kin.joint_range[:, 1]
  outside = (clip.joint_pos < lo - JOINT_LIMIT_TOL) | (clip.joint_pos > hi + JOINT_LIMIT_TOL)
  if outside.any() and not clip_to_limits:
    frame, j = (int(i) for i in np.argwhere(outside)[0])
    raise MotionError(
        f"clip {name!r}: field 'joint_pos' frame {frame} joint {kin.joint_names[j]!r}: "
        f"{clip.joint_pos[frame, j]:.4f} rad is outside its range "
        f"[{lo[j]:.4f}, {hi[j]:.4f}] ({int(outside.sum())} values in all); pass "
        "--clip-to-limits to clamp them")
  if outside.any():
    clip = kin.make_clip(clip.fps, clip.root_pos_w, clip.root_quat_w,
                         np.clip(clip.joint_pos, lo, hi),
                         {**clip.meta, "clamped_to_limits": int(outside.sum())})
  soles = kin.sole_heights(kin.forward(kin.clip_qpos(clip)))
  low = soles.min(axis=1)
  if (low < -floor_tolerance).any():
    frame = int(np.argmin(low))
    raise MotionError(
        f"clip {name!r}: field 'body_pos_w' frame {frame}: a sole is {-low[frame] * 1e3:.1f} "
        f"mm below the floor; allowed: at most {floor_tolerance * 1e3:.1f} mm (retarget "
        "or import with grounding)")
  return clip
