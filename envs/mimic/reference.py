"""The motion reference of the mimic task: every clip on the device as padded arrays,
indexed by (clip, frame) inside jit, and the start-frame bins of adaptive sampling.

Clips come from `envs.motions` (the shipped library, a folder or files), are validated
for the robot and resampled to the task's control rate, and padded to the longest clip
by repeating their last frame, so a lookup never reads past a clip's end.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import jax
import jax.numpy as jp
import numpy as np

from envs.motions import MotionClip, MotionError, kinematics, load_clip, validate
from envs.motions.library import library_files
from envs.motions.resample import resample

LIBRARY = "library"


def motion_files(spec: str, robot: str) -> list[pathlib.Path]:
  """The clip files that `spec` names: "library" (the robot's shipped library), a
  folder of npz files, or comma-separated files and folders, in that order."""
  files: list[pathlib.Path] = []
  for entry in (e.strip() for e in str(spec).split(",")):
    if not entry:
      continue
    if entry == LIBRARY:
      files += library_files(robot)
      continue
    path = pathlib.Path(entry).expanduser()
    if path.is_dir():
      found = sorted(path.glob("*.npz"))
      if not found:
        raise MotionError(f"config key 'motions': folder {entry!r} holds no .npz clip")
      files += found
    elif path.is_file():
      files.append(path)
    else:
      raise MotionError(f"config key 'motions': {entry!r} is neither a clip file nor a "
                        f"folder; allowed: {LIBRARY!r}, folders and .npz files, "
                        "comma-separated")
  if not files:
    raise MotionError(f"config key 'motions' got {spec!r}: no clips; allowed: "
                      f"{LIBRARY!r}, folders and .npz files, comma-separated")
  return files


def load_clips(spec: str, robot: str, ctrl_dt: float) -> list[MotionClip]:
  """The clips of `spec`, each validated for `robot` and at 1 / ctrl_dt frames per s.
  A file is read once per process while it is unchanged (envs are built repeatedly,
  e.g. by the evaluator)."""
  files = tuple((str(p), p.stat().st_mtime_ns) for p in motion_files(spec, robot))
  return list(_load_clips(files, robot, float(ctrl_dt)))


@functools.lru_cache(maxsize=8)
def _load_clips(files: tuple[tuple[str, int], ...], robot: str,
                ctrl_dt: float) -> tuple[MotionClip, ...]:
  kin = kinematics(robot)
  clips = []
  for path, _ in files:
    path = pathlib.Path(path)
    clip = validate(load_clip(path), kin)
    if abs(clip.fps * ctrl_dt - 1.0) > 1e-6:
      clip = resample(clip, 1.0 / ctrl_dt, kin)
    if clip.num_frames < 3:
      raise MotionError(f"clip {clip.name!r} ({path}): {clip.num_frames} frames at the "
                        "control rate; allowed: at least 3")
    clips.append(clip)
  return tuple(clips)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Reference:
  """[clip, frame, ...] arrays of every clip, padded; world frame, w-first quaternions."""

  joint_pos: jax.Array      # [C, T, J]
  joint_vel: jax.Array      # [C, T, J]
  root_pos: jax.Array       # [C, T, 3]
  root_quat: jax.Array      # [C, T, 4]
  root_lin_vel: jax.Array   # [C, T, 3] world frame
  root_ang_vel: jax.Array   # [C, T, 3] world frame
  keypoints: jax.Array      # [C, T, K, 3] world positions of the keypoint bodies
  lengths: jax.Array        # [C] frames of each clip

  def at(self, clip: jax.Array, frame: jax.Array) -> dict[str, jax.Array]:
    """The reference of one env at (clip, frame); frame is clamped to the clip."""
    frame = jp.clip(frame, 0, self.lengths[clip] - 1)
    return {f.name: getattr(self, f.name)[clip, frame]
            for f in dataclasses.fields(self) if f.name != "lengths"}


def build_reference(clips: list[MotionClip], keypoint_bodies: tuple[str, ...]) -> Reference:
  longest = max(c.num_frames for c in clips)
  pad = lambda a: np.concatenate([a, np.repeat(a[-1:], longest - len(a), axis=0)])
  def stack(get):
    return jp.asarray(np.stack([pad(np.asarray(get(c), np.float32)) for c in clips]))
  ids = lambda c: [c.body_index(b) for b in keypoint_bodies]
  return Reference(
      joint_pos=stack(lambda c: c.joint_pos), joint_vel=stack(lambda c: c.joint_vel),
      root_pos=stack(lambda c: c.root_pos_w), root_quat=stack(lambda c: c.root_quat_w),
      root_lin_vel=stack(lambda c: c.body_lin_vel_w[:, 0]),
      root_ang_vel=stack(lambda c: c.body_ang_vel_w[:, 0]),
      keypoints=stack(lambda c: c.body_pos_w[:, ids(c)]),
      lengths=jp.asarray([c.num_frames for c in clips], jp.int32))


@dataclasses.dataclass(frozen=True)
class Bins:
  """Start-frame bins of `bin_frames` frames over every clip (BeyondMimic's adaptive
  sampling): bin b covers frames [start[b], start[b] + bin_frames) of clip[b]."""

  clip: jax.Array    # [NB] int32
  start: jax.Array   # [NB] int32
  size: jax.Array    # [NB] int32 frames that may start an episode (>= 1)

  @classmethod
  def of(cls, lengths: list[int], bin_frames: int) -> "Bins":
    clip, start, size = [], [], []
    for c, n in enumerate(lengths):
      last_start = n - 2   # an episode needs at least one step of its clip
      for s in range(0, last_start + 1, bin_frames):
        clip.append(c)
        start.append(s)
        size.append(min(bin_frames, last_start + 1 - s))
    return cls(jp.asarray(clip, jp.int32), jp.asarray(start, jp.int32),
               jp.asarray(size, jp.int32))

  @property
  def count(self) -> int:
    return int(self.clip.shape[0])

  def bin_of(self, clip: jax.Array, frame: jax.Array) -> jax.Array:
    """The bin that holds (clip, frame); the clip's last bin past its last start."""
    inside = (self.clip == clip) & (self.start <= frame)
    return jp.argmax(jp.where(inside, self.start, -1))

  def sample(self, key: jax.Array, failures: jax.Array, uniform_fraction: float,
             kernel: tuple[float, ...]) -> tuple[jax.Array, jax.Array]:
    """(clip, frame) of an episode start: a bin drawn by how often episodes failed in
    it and the bins just after it (`kernel[k]` weighs the failures k bins later, so
    starts come a little ahead of where the policy fails), mixed with a uniform share
    `uniform_fraction`, then a frame uniform inside the bin."""
    k_bin, k_frame = jax.random.split(key)
    spread = sum(w * jp.pad(failures, (0, k))[k:] for k, w in enumerate(kernel))
    total = spread.sum()
    adaptive = jp.where(total > 0, spread / jp.maximum(total, 1e-12), 1.0 / self.count)
    probs = uniform_fraction / self.count + (1.0 - uniform_fraction) * adaptive
    b = jax.random.choice(k_bin, self.count, p=probs)
    offset = jax.random.randint(k_frame, (), 0, self.size[b])
    return self.clip[b], self.start[b] + offset
