"""Videos of evaluation episodes: one env's trajectory per held command (or the whole run),
rendered headless with the motion library's renderer (envs/motions/render.py: EGL or
OSMesa, a camera following the base), with the command (green) and the base's velocity
(orange) drawn as arrows on the floor, or, for motion imitation, the reference motion as
a translucent ghost.
"""

from __future__ import annotations

import copy
import os
import pathlib
from typing import NamedTuple, Sequence

import mujoco
import numpy as np

from envs.motions import render
from envs.motions.kinematics import heading

WIDTH, HEIGHT, FPS = 480, 360, 30.0
COMMAND_RGBA = (0.1, 0.8, 0.2, 0.9)   # the command: green
VELOCITY_RGBA = (1.0, 0.55, 0.1, 0.9)  # the base's velocity: orange
ARROW_HEIGHT = 0.03                    # m: arrows lie on the floor, where the body hides none
ARROW_SCALE = 1.5                      # m of arrow per m/s
CAMERA_SPREAD = 0.6                    # m: a wider view than a clip's, room for the labels


class Segment(NamedTuple):
  """One env's stretch of an evaluation: qpos, qvel [T, ...] after each control step,
  the held command [3] (or None) and the reference motion's qpos [T, nq] (or None)."""

  qpos: np.ndarray
  qvel: np.ndarray
  title: str
  command: np.ndarray | None = None
  ghost_qpos: np.ndarray | None = None


def _body_to_world(v_xy: np.ndarray, yaw: float) -> np.ndarray:
  c, s = np.cos(yaw), np.sin(yaw)
  return np.array([c * v_xy[0] - s * v_xy[1], s * v_xy[0] + c * v_xy[1], 0.0])


def _label(image: np.ndarray, lines: Sequence[str]) -> np.ndarray:
  """`lines` written on the image's top left, white on a dark band."""
  from PIL import Image, ImageDraw, ImageFont  # noqa: PLC0415

  picture = Image.fromarray(image)
  draw = ImageDraw.Draw(picture)
  try:
    font = ImageFont.load_default(size=13)
  except TypeError:   # Pillow < 10.1: the fixed bitmap font
    font = ImageFont.load_default()
  draw.rectangle((0, 0, image.shape[1], 6 + 15 * len(lines)), fill=(0, 0, 0))
  for i, line in enumerate(lines):
    draw.text((6, 3 + 15 * i), line, fill=(255, 255, 255), font=font)
  return np.asarray(picture)


def check_video_path(out_path: str | os.PathLike) -> pathlib.Path:
  """Fails fast on a video this module could not write (e.g. not an .mp4)."""
  return render.check_video_args(out_path, WIDTH, HEIGHT, FPS)


def render_segments(model: mujoco.MjModel, segments: Sequence[Segment], ctrl_dt: float,
                    out_path: str | os.PathLike, width: int = WIDTH, height: int = HEIGHT,
                    fps: float = FPS) -> pathlib.Path:
  """Writes the segments one after the other as an mp4 (the control steps nearest each
  video frame). `model`: the env's MjModel (floor, terrain and robot), not modified."""
  out_path = render.check_video_args(out_path, width, height, fps)
  images = []
  with render.PoseRenderer(copy.deepcopy(model), width, height, shadows=False) as renderer:
    for seg in segments:
      steps = len(seg.qpos)
      times = np.arange(int(np.floor(steps * ctrl_dt * fps + 1e-6))) / fps
      height_m = float(np.median(seg.qpos[:, 2]))
      for t in np.minimum(np.round(times / ctrl_dt).astype(int), steps - 1):
        q, v = seg.qpos[t], seg.qvel[t]
        yaw = float(heading(q[3:7])[0])
        base = np.array([q[0], q[1], ARROW_HEIGHT], np.float64)
        lines = [f"{seg.title}  t {t * ctrl_dt:5.2f} s"]
        arrows = []
        body_vel = _body_to_world(v[:2], -yaw)   # world-frame qvel[0:2] into the base frame
        if seg.command is not None:
          c = seg.command
          arrows.append((base, base + ARROW_SCALE * _body_to_world(c[:2], yaw), COMMAND_RGBA))
          lines.append(f"command  vx {c[0]:+.2f}  vy {c[1]:+.2f}  wz {c[2]:+.2f}")
        arrows.append((base, base + ARROW_SCALE * np.array([v[0], v[1], 0.0]), VELOCITY_RGBA))
        lines.append(f"base     vx {body_vel[0]:+.2f}  vy {body_vel[1]:+.2f}  wz {v[5]:+.2f}")
        ghost = None if seg.ghost_qpos is None else seg.ghost_qpos[t]
        camera = render.follow_camera(np.asarray(q[:2], np.float64), height_m, CAMERA_SPREAD)
        images.append(_label(renderer.draw(q, camera, ghost, arrows), lines))
  return render.write_video(out_path, images, fps)
