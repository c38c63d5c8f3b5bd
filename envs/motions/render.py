"""Headless pictures of robots and motion clips: one pose, a strip of frames (PNG), a
video (mp4), with the camera following the root and, optionally, a reference clip drawn
as a translucent second robot beside (or over) the first, and arrows over the scene
(the evaluator's videos draw the command with them, pvp_jax/eval_video.py).

MuJoCo renders offscreen through OpenGL. Without a display the backend must be EGL
(Mesa's software EGL works on CPU-only Linux) or OSMesa; MuJoCo picks it from MUJOCO_GL
when it is imported, so `gl_backend` sets it (EGL, else OSMesa) where the user has not.
Videos need an ffmpeg binary: the one on PATH, else the `imageio-ffmpeg` wheel's.
"""

from __future__ import annotations

import importlib
import os
import pathlib
import shutil
import sys
from typing import Sequence

import mujoco
import numpy as np

import robots
from envs.motions.clip import MotionClip, MotionError
from envs.motions.kinematics import kinematics

# Geom groups drawn: 0-3 hold every geom of both models (primitives, collision shapes,
# visual meshes); with meshes, the robot's other geoms are made transparent instead.
GEOM_GROUPS = (0, 1, 2, 3)
GHOST_RGBA = (0.35, 0.65, 1.0, 0.45)   # the reference robot: translucent blue
ARROW_WIDTH = 0.02                     # m, shaft of an arrow drawn over the scene
_GL_MODULES = {"egl": "mujoco.egl", "osmesa": "mujoco.osmesa"}


def gl_backend() -> str:
  """The OpenGL backend offscreen rendering uses ("egl", "osmesa", or the user's
  MUJOCO_GL). With no display and no MUJOCO_GL, chooses EGL, else OSMesa, before the
  first context is made (a failed attempt with another backend can abort the process)."""
  from mujoco.rendering.classic import gl_context
  user = os.environ.get("MUJOCO_GL", "").strip().lower()
  headless = sys.platform.startswith("linux") and not (
      os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
  if user or not headless:
    if getattr(gl_context, "_MUJOCO_GL", user) != user:
      importlib.reload(gl_context)   # MUJOCO_GL was set after mujoco was imported
    return user or "glfw"
  for backend, module in _GL_MODULES.items():
    os.environ["MUJOCO_GL"] = backend
    if os.environ.get("PYOPENGL_PLATFORM") not in (None, backend):
      os.environ.pop("PYOPENGL_PLATFORM")
    importlib.reload(gl_context)
    if getattr(gl_context, "GLContext", object).__module__ == module:
      return backend
  os.environ.pop("MUJOCO_GL")
  raise MotionError("rendering: no display and no OpenGL backend loads (tried MUJOCO_GL="
                    f"{list(_GL_MODULES)}); install Mesa's EGL (libegl1) or OSMesa "
                    "(libosmesa6), or set MUJOCO_GL")


def scene_option() -> mujoco.MjvOption:
  option = mujoco.MjvOption()
  option.geomgroup[:] = 0
  for g in GEOM_GROUPS:
    option.geomgroup[g] = 1
  return option


def follow_camera(lookat_xy: np.ndarray, root_height: float,
                  spread: float = 0.0) -> mujoco.MjvCamera:
  """A camera on a point of the floor plane at a robot's pelvis height: the pelvis
  stands at about half the robot's height, so this frames the whole body. `spread`
  (m) widens the view for a second robot beside the first."""
  camera = mujoco.MjvCamera()
  camera.type = mujoco.mjtCamera.mjCAMERA_FREE
  camera.lookat[:] = (lookat_xy[0], lookat_xy[1], 0.85 * root_height)
  camera.distance = 2.9 * root_height + 1.2 * spread
  camera.azimuth = 150.0
  camera.elevation = -12.0
  return camera


class PoseRenderer:
  """An offscreen renderer of one model; draws poses, with an optional ghost pose of
  the same model in the same picture. Shadows cost most of a software-rendered frame:
  `shadows=False` suits long videos."""

  def __init__(self, model: mujoco.MjModel, width: int, height: int, shadows: bool = True):
    if width <= 0 or height <= 0:
      raise MotionError(f"rendering: size {width}x{height}; allowed: positive width and "
                        "height")
    gl_backend()
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    self.model = model
    self.data = mujoco.MjData(model)
    self.ghost = mujoco.MjData(model)
    self.option = scene_option()
    self.shadows = shadows
    self.renderer = mujoco.Renderer(model, height=height, width=width)

  def __enter__(self) -> "PoseRenderer":
    return self

  def __exit__(self, *exc) -> None:
    self.renderer.close()

  def draw(self, qpos: np.ndarray, camera: mujoco.MjvCamera,
           ghost_qpos: np.ndarray | None = None,
           arrows: Sequence[tuple[np.ndarray, np.ndarray, Sequence[float]]] = ()
           ) -> np.ndarray:
    """RGB image [H, W, 3] of the model at `qpos` (and translucent at `ghost_qpos`),
    with `arrows` (start xyz, end xyz, rgba; world frame) drawn over the scene."""
    self.data.qpos[:] = qpos
    mujoco.mj_forward(self.model, self.data)
    scene = self.renderer.scene
    self.renderer.update_scene(self.data, camera=camera, scene_option=self.option)
    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
    if ghost_qpos is not None:
      self.ghost.qpos[:] = ghost_qpos
      mujoco.mj_kinematics(self.model, self.ghost)
      first = scene.ngeom
      mujoco.mjv_addGeoms(self.model, self.ghost, self.option, mujoco.MjvPerturb(),
                          mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
      for i in range(first, scene.ngeom):
        scene.geoms[i].rgba[:] = GHOST_RGBA
    for start, end, rgba in arrows:
      if scene.ngeom >= scene.maxgeom:
        break
      geom = scene.geoms[scene.ngeom]
      mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                          np.zeros(9), np.asarray(rgba, np.float32))
      mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, ARROW_WIDTH,
                           np.asarray(start, np.float64), np.asarray(end, np.float64))
      scene.ngeom += 1
    return self.renderer.render()

  def draw_on_root(self, qpos: np.ndarray, root_body: str) -> np.ndarray:
    """RGB image of the model at `qpos`, the camera on the root body."""
    self.data.qpos[:] = qpos
    mujoco.mj_kinematics(self.model, self.data)
    root = self.data.xpos[self.model.body(root_body).id].copy()
    return self.draw(qpos, follow_camera(root[:2], root[2]))


def render_pose(model: mujoco.MjModel, qpos: np.ndarray, root_body: str, width: int,
                height: int, meshes_only: bool = False) -> np.ndarray:
  """RGB image of the model at `qpos`, camera on the root body; with `meshes_only`,
  the robot is drawn by its mesh geoms alone."""
  if meshes_only:
    primitives = (model.geom_type != mujoco.mjtGeom.mjGEOM_MESH) & (model.geom_bodyid != 0)
    model.geom_rgba[primitives, 3] = 0.0
  with PoseRenderer(model, width, height) as renderer:
    return renderer.draw_on_root(qpos, root_body)


# --- clips ------------------------------------------------------------------------------


def _robot(clip: MotionClip) -> str:
  robot = clip.meta.get("robot")
  if robot not in robots.NAMES:
    raise MotionError(f"clip {clip.name!r}: meta 'robot' is {robot!r}; rendering needs "
                      f"one of {list(robots.NAMES)}")
  return robot


def clip_frames(clip: MotionClip, frames: Sequence[int], width: int, height: int,
                reference: MotionClip | None = None,
                reference_offset: Sequence[float] = (0.0, 1.0, 0.0),
                shadows: bool = True) -> list[np.ndarray]:
  """Images of `clip` at frame indices `frames`, the camera following its root; with
  `reference`, that clip (same robot, matched by time) drawn translucent, moved by
  `reference_offset` (m, world frame; zeros draw it over the robot)."""
  robot = _robot(clip)
  kin = kinematics(robot)
  qpos = kin.clip_qpos(clip)
  offset = np.asarray(reference_offset, np.float64).reshape(3)
  ghost = None
  if reference is not None:
    if _robot(reference) != robot:
      raise MotionError(f"clip {reference.name!r}: a reference of robot "
                        f"{reference.meta.get('robot')!r} beside {robot!r}; allowed: the "
                        "same robot")
    ghost = kin.clip_qpos(reference)
    ghost[:, kin.root_qpos:kin.root_qpos + 3] += offset
  height_m = float(np.median(clip.root_pos_w[:, 2]))
  images = []
  with PoseRenderer(robots.get(robot).load_model(), width, height, shadows) as renderer:
    for i in frames:
      lookat = clip.root_pos_w[i, :2].astype(np.float64)
      ghost_q = None
      if ghost is not None:
        j = min(int(round(i / clip.fps * reference.fps)), reference.num_frames - 1)
        ghost_q = ghost[j]
        lookat = 0.5 * (lookat + ghost_q[kin.root_qpos:kin.root_qpos + 2])
      camera = follow_camera(lookat, height_m, spread=float(np.linalg.norm(offset[:2])))
      images.append(renderer.draw(qpos[i], camera, ghost_q))
  return images


def strip_frames(clip: MotionClip, frames: Sequence[int] | None = None,
                 every_s: float | None = None, count: int = 6) -> list[int]:
  """Frame indices of a strip: `frames` as given, or one every `every_s` seconds, or
  `count` spread evenly over the clip."""
  if frames is not None and every_s is not None:
    raise MotionError(f"clip {clip.name!r}: give frames or every_s, not both")
  if frames is not None:
    frames = [int(f) for f in frames]
    bad = [f for f in frames if not 0 <= f < clip.num_frames]
    if bad or not frames:
      raise MotionError(f"clip {clip.name!r}: frames {bad or frames}; allowed: a "
                        f"non-empty list in 0..{clip.num_frames - 1}")
    return frames
  if every_s is not None:
    if not every_s > 0:
      raise MotionError(f"clip {clip.name!r}: every_s={every_s!r}; allowed: > 0 s")
    step = max(1, int(round(every_s * clip.fps)))
    return list(range(0, clip.num_frames, step))
  return sorted(set(np.linspace(0, clip.num_frames - 1, count).round().astype(int).tolist()))


def render_strip(clip: MotionClip, out_png: str | os.PathLike,
                 frames: Sequence[int] | None = None, every_s: float | None = None,
                 width: int = 240, height: int = 320, reference: MotionClip | None = None,
                 reference_offset: Sequence[float] = (0.0, 1.0, 0.0)) -> pathlib.Path:
  """Writes a PNG of frames of `clip` side by side (see `strip_frames`, `clip_frames`)."""
  out_png = pathlib.Path(out_png)
  if out_png.suffix.lower() != ".png":
    raise MotionError(f"render_strip: {str(out_png)!r} must end in .png")
  images = clip_frames(clip, strip_frames(clip, frames, every_s), width, height,
                       reference, reference_offset)
  import mediapy
  out_png.parent.mkdir(parents=True, exist_ok=True)
  mediapy.write_image(out_png, np.concatenate(images, axis=1))
  return out_png


def ffmpeg_path() -> str:
  """The ffmpeg binary videos are written with: PATH's, else the imageio-ffmpeg wheel's."""
  found = shutil.which("ffmpeg")
  if found:
    return found
  try:
    import imageio_ffmpeg
    return imageio_ffmpeg.get_ffmpeg_exe()
  except (ImportError, RuntimeError) as e:
    raise MotionError("render_video: no ffmpeg binary on PATH and none from the "
                      f"imageio-ffmpeg package ({e}); `pip install imageio-ffmpeg`") from e


def render_video(clip: MotionClip, out_path: str | os.PathLike, width: int = 480,
                 height: int = 360, fps: float = 30.0, reference: MotionClip | None = None,
                 reference_offset: Sequence[float] = (0.0, 1.0, 0.0),
                 shadows: bool = False) -> pathlib.Path:
  """Writes `clip` as an H.264 mp4 at `fps` frames per second of real time (the clip's
  frames nearest each video frame); `reference` and `shadows` as in `clip_frames`."""
  out_path = check_video_args(out_path, width, height, fps)
  times = np.arange(int(np.floor(clip.duration * fps + 1e-6)) + 1) / fps
  frames = np.minimum(np.round(times * clip.fps).astype(int), clip.num_frames - 1)
  images = clip_frames(clip, frames.tolist(), width, height, reference, reference_offset,
                       shadows)
  return write_video(out_path, images, fps)


def check_video_args(out_path: str | os.PathLike, width: int, height: int,
                     fps: float) -> pathlib.Path:
  """Fails fast, before any frame is rendered, on a video that could not be written."""
  out_path = pathlib.Path(out_path)
  if out_path.suffix.lower() != ".mp4":
    raise MotionError(f"render_video: {str(out_path)!r} must end in .mp4")
  if width % 2 or height % 2:
    raise MotionError(f"render_video: size {width}x{height}; allowed: even width and "
                      "height (H.264 with 4:2:0 colour)")
  if not fps > 0:
    raise MotionError(f"render_video: fps={fps!r}; allowed: > 0")
  return out_path


def write_video(out_path: str | os.PathLike, images: Sequence[np.ndarray],
                fps: float) -> pathlib.Path:
  """Writes RGB images [H, W, 3] as an H.264 mp4 at `fps` frames per second."""
  import mediapy
  out_path = pathlib.Path(out_path)
  mediapy.set_ffmpeg(ffmpeg_path())
  out_path.parent.mkdir(parents=True, exist_ok=True)
  mediapy.write_video(out_path, images, fps=fps)
  return out_path
