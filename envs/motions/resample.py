"""Time operations on clips: resampling to a control rate, repeating a loop, reversing,
and composing clips into one sequence with smooth transitions.

They act on the kinematic state (root position, root orientation, joints): positions and
joints interpolate linearly, the root orientation by slerp, and every result is rebuilt
through the robot's forward kinematics, so bodies and velocities stay consistent.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from envs.motions.clip import MotionClip, MotionError
from envs.motions.kinematics import RobotKinematics, heading, quats, rotations


@dataclasses.dataclass(frozen=True)
class States:
  """Root pose and joints of T frames; the part of a clip that time operations touch."""

  root_pos: np.ndarray    # [T, 3]
  root_quat: np.ndarray   # [T, 4] w-first
  joint_pos: np.ndarray   # [T, J]

  @classmethod
  def of(cls, clip: MotionClip) -> "States":
    return cls(clip.root_pos_w.astype(np.float64), clip.root_quat_w.astype(np.float64),
               clip.joint_pos.astype(np.float64))

  def __len__(self) -> int:
    return self.joint_pos.shape[0]

  def take(self, index) -> "States":
    return States(self.root_pos[index], self.root_quat[index], self.joint_pos[index])

  @staticmethod
  def stack(parts: Sequence["States"]) -> "States":
    return States(*(np.concatenate([getattr(p, f.name) for p in parts])
                    for f in dataclasses.fields(States)))


def sample_states(times: np.ndarray, states: States, new_times: np.ndarray) -> States:
  """`states` at `times` (increasing) interpolated at `new_times` inside their span."""
  times = np.asarray(times, np.float64)
  if times.shape != (len(states),) or np.any(np.diff(times) <= 0):
    raise MotionError("sample_states: times must increase strictly, one per frame")
  new_times = np.clip(new_times, times[0], times[-1])   # rounding past the ends
  lerp = lambda x: np.stack([np.interp(new_times, times, col) for col in x.T], axis=1)
  root_quat = quats(Slerp(times, rotations(states.root_quat))(new_times))
  return States(lerp(states.root_pos), root_quat, lerp(states.joint_pos))


def uniform_times(start: float, end: float, fps: float) -> np.ndarray:
  """Frames at 1 / fps from `start`, through `end` when it lands on the grid."""
  count = int(np.floor((end - start) * fps + 1e-6)) + 1
  return start + np.arange(count) / fps


def resample(clip: MotionClip, fps: float, kin: RobotKinematics) -> MotionClip:
  """`clip` at `fps` frames per second; bodies by FK, velocities by finite differences."""
  if not fps > 0:
    raise MotionError(f"resample: fps={fps!r}; allowed: a positive number")
  times = np.arange(clip.num_frames) / clip.fps
  states = sample_states(times, States.of(clip), uniform_times(0.0, times[-1], fps))
  return build(kin, fps, states, clip.meta)


def build(kin: RobotKinematics, fps: float, states: States, meta: dict) -> MotionClip:
  return kin.make_clip(fps, states.root_pos, states.root_quat, states.joint_pos, meta)


def retime(clip: MotionClip, speed: float, kin: RobotKinematics) -> MotionClip:
  """The clip played `speed` times as fast (below 1: slower), at its own rate."""
  if not speed > 0:
    raise MotionError(f"retime: speed={speed!r}; allowed: a positive number")
  times = np.arange(clip.num_frames) / (clip.fps * speed)
  states = sample_states(times, States.of(clip), uniform_times(0.0, times[-1], clip.fps))
  return build(kin, clip.fps, states, {**clip.meta, "speed": speed})


def _planar_move(states: States, yaw: float, pivot: np.ndarray, target: np.ndarray) -> States:
  """Rotates `states` about z by `yaw` around the point `pivot` (xy) and moves the pivot
  to `target` (xy): a change of where the motion happens, not of the motion."""
  turn = Rotation.from_euler("z", yaw)
  pos = states.root_pos.copy()
  pos[:, :2] = turn.apply(np.c_[pos[:, :2] - pivot, np.zeros(len(pos))])[:, :2] + target
  return States(pos, quats(turn * rotations(states.root_quat)), states.joint_pos)


def _align(states: States, to: States) -> States:
  """`states` moved on the floor so that its first frame stands where `to`'s last frame
  stands, facing the same way."""
  yaw = heading(to.root_quat[-1:])[0] - heading(states.root_quat[:1])[0]
  return _planar_move(states, yaw, states.root_pos[0, :2], to.root_pos[-1, :2])


def close_loop(states: States, blend_frames: int, joint_range: np.ndarray) -> States:
  """A cycle whose last frame has the first frame's joints and root height: the last
  `blend_frames` frames ease into them (mocap loops seldom close exactly), joints kept
  inside `joint_range` [J, 2]."""
  n = max(1, min(blend_frames, len(states) // 3))
  w = np.r_[_smoothstep(n - 1), 1.0][:, None] if n > 1 else np.ones((1, 1))
  joints, root_pos = states.joint_pos.copy(), states.root_pos.copy()
  joints[-n:] += w * (joints[0] - joints[-1])
  root_pos[-n:, 2] += w[:, 0] * (root_pos[0, 2] - root_pos[-1, 2])
  return States(root_pos, states.root_quat, np.clip(joints, *joint_range.T))


def repeat(clip: MotionClip, count: int, kin: RobotKinematics,
           blend_s: float = 0.3) -> MotionClip:
  """A looping clip played `count` times; each cycle starts where the last one ended, so
  the root's travel and turning accumulate. The cycle's last frame is its first pose,
  displaced (`close_loop` over `blend_s`): it is kept once, at the very end."""
  if count < 1:
    raise MotionError(f"repeat: count={count!r}; allowed: an integer >= 1")
  closed = (close_loop(States.of(clip), int(round(blend_s * clip.fps)), kin.joint_range)
            if count > 1 else States.of(clip))
  cycle = closed
  parts = [cycle.take(slice(0, -1))]
  for _ in range(count - 1):
    cycle = _align(closed, cycle)
    parts.append(cycle.take(slice(0, -1)))
  parts.append(cycle.take(slice(-1, None)))
  return build(kin, clip.fps, States.stack(parts), {**clip.meta, "repeats": count})


def reverse(clip: MotionClip, kin: RobotKinematics) -> MotionClip:
  """The clip played backwards (a forward walk becomes a backward walk)."""
  return build(kin, clip.fps, States.of(clip).take(slice(None, None, -1)),
               {**clip.meta, "reversed": True})


def clear_floor(clip: MotionClip, kin: RobotKinematics) -> MotionClip:
  """`clip` with each frame lifted just enough that no part of the robot is below the
  floor (interpolated and blended frames can dip a few millimetres under it)."""
  states = States.of(clip)
  depth = -kin.lowest_body_point(kin.forward(kin.clip_qpos(clip)))
  if depth.max() <= 0.0:
    return clip
  root_pos = states.root_pos.copy()
  root_pos[:, 2] += np.maximum(depth, 0.0)
  return build(kin, clip.fps, States(root_pos, states.root_quat, states.joint_pos), clip.meta)


def _smoothstep(n: int) -> np.ndarray:
  s = np.arange(1, n + 1) / (n + 1)
  return s * s * (3.0 - 2.0 * s)


def concatenate(clips: Sequence[MotionClip], kin: RobotKinematics,
                transition_s: float = 0.5, meta: dict | None = None) -> MotionClip:
  """One clip of `clips` in sequence. Each clip starts where the previous one ended
  (on the floor, facing the same way); between them, `transition_s` seconds blend the
  last pose into the next first pose (smoothstep on joints and root height, slerp on
  the root orientation)."""
  if not clips:
    raise MotionError("concatenate: no clips given")
  fps = clips[0].fps
  for c in clips:
    if abs(c.fps - fps) > 1e-6:
      raise MotionError(f"concatenate: clip {c.name!r} runs at {c.fps} fps, the first "
                        f"at {fps}; resample them to one rate first")
  n = int(round(transition_s * fps))
  sequence = States.of(clips[0])
  parts = [sequence]
  for c in clips[1:]:
    nxt = _align(States.of(c), sequence)
    if n > 0:
      s = _smoothstep(n)[:, None]
      a, b = sequence.take(slice(-1, None)), nxt.take(slice(0, 1))
      blend = Slerp([0.0, 1.0], rotations(np.r_[a.root_quat, b.root_quat]))(s[:, 0])
      parts.append(States((1 - s) * a.root_pos + s * b.root_pos, quats(blend),
                          (1 - s) * a.joint_pos + s * b.joint_pos))
    parts.append(nxt)
    sequence = nxt
  sources = [c.meta.get("source", c.name) for c in clips]
  return build(kin, fps, States.stack(parts),
               {**(meta or {}), "sources": sources, "transition_s": transition_s})
