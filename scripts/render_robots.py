"""Renders each robot model in its `stand` keyframe to docs/<robot>_stand.png, headless;
with --trajectory, a filmstrip of one env of `pvp_jax.evaluate --trajectories` instead.

Offscreen OpenGL: MUJOCO_GL=egl (the default set here) works on CPU-only Linux through
Mesa's software EGL; set MUJOCO_GL=osmesa where only OSMesa is installed.

Usage (from the repository root):
  python scripts/render_robots.py                       # every robot, primitive geoms
  python scripts/render_robots.py --robots oli
  python scripts/render_robots.py --mesh-dir oli=/path/to/HU_D04_description/meshes/HU_D04_01
  python scripts/render_robots.py --robots g1 --trajectory traj.npz --env 14 \
      --width 200 --height 270 --out docs/g1_walk.png   # every 50th step of env 14's MJX side
"""

from __future__ import annotations

import argparse
import importlib
import os
import pathlib
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from envs.motions.render import PoseRenderer, render_pose  # noqa: E402

ROBOTS = ("oli", "g1")


def parse_mesh_dirs(items: list[str]) -> dict[str, pathlib.Path]:
  mesh_dirs = {}
  for item in items:
    robot, sep, path = item.partition("=")
    if not sep or robot not in ROBOTS or not path:
      raise SystemExit(f"--mesh-dir {item!r}: expected ROBOT=PATH with ROBOT in {ROBOTS}")
    mesh_dirs[robot] = pathlib.Path(path)
  return mesh_dirs


def render_stand(model: mujoco.MjModel, keyframe: str, root_body: str, width: int,
                 height: int, meshes_only: bool = False) -> np.ndarray:
  """RGB image of the model posed at `keyframe`, camera on the root body; with
  `meshes_only`, the robot is drawn by its mesh geoms alone."""
  key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, keyframe)
  if key < 0:
    raise KeyError(f"model has no keyframe {keyframe!r}")
  data = mujoco.MjData(model)
  mujoco.mj_resetDataKeyframe(model, data, key)
  return render_pose(model, data.qpos, root_body, width, height, meshes_only)


def trajectory_qpos(path: pathlib.Path, env: int, side: str, nq: int) -> np.ndarray:
  """[T, nq] qpos of one env from an evaluator trajectory file, checked against the model."""
  with np.load(path) as data:
    key = f"qpos_{side}"
    if key not in data:
      raise SystemExit(f"--trajectory {path}: no {key!r}; it holds {sorted(data.files)}")
    qpos = data[key]
  if qpos.ndim != 3 or qpos.shape[2] != nq:
    raise SystemExit(f"--trajectory {path}: {key} has shape {qpos.shape}; allowed: "
                     f"[steps, envs, {nq}] (this robot's nq)")
  if not 0 <= env < qpos.shape[1]:
    raise SystemExit(f"--env {env}: allowed 0..{qpos.shape[1] - 1} ({path})")
  return qpos[:, env]


def render_filmstrip(model: mujoco.MjModel, qpos: np.ndarray, root_body: str, every: int,
                     width: int, height: int) -> np.ndarray:
  """Frames of `qpos` every `every` steps, side by side, the camera on the root body."""
  with PoseRenderer(model, width, height) as renderer:
    frames = [renderer.draw_on_root(q, root_body) for q in qpos[::every]]
  return np.concatenate(frames, axis=1)


def filmstrip_main(args) -> int:
  if len(args.robots) != 1 or args.out is None or args.frame_steps <= 0:
    raise SystemExit("--trajectory needs one --robots name, --out PATH and --frame-steps "
                     f"> 0; got {args.robots}, {args.out}, {args.frame_steps}")
  robot = importlib.import_module(f"robots.{args.robots[0]}")
  model = robot.load_model()
  qpos = trajectory_qpos(args.trajectory, args.env, args.side, model.nq)
  image = render_filmstrip(model, qpos, robot.SPEC.root_body, args.frame_steps,
                           args.width, args.height)
  args.out.parent.mkdir(parents=True, exist_ok=True)
  plt.imsave(args.out, image)
  print(f"wrote {args.out} ({len(qpos[::args.frame_steps])} frames of env {args.env})")
  return 0


def main() -> int:
  parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
  parser.add_argument("--mesh-dir", action="append", default=[], metavar="ROBOT=PATH",
                      help="vendor mesh folder for a robot's visual meshes")
  parser.add_argument("--out-dir", type=pathlib.Path, default=REPO_ROOT / "docs")
  parser.add_argument("--width", type=int, default=640)
  parser.add_argument("--height", type=int, default=800)
  parser.add_argument("--trajectory", type=pathlib.Path, default=None,
                      help="a `pvp_jax.evaluate --trajectories` file: render a filmstrip")
  parser.add_argument("--env", type=int, default=0, help="the trajectory's env to render")
  parser.add_argument("--side", default="mjx", choices=("mjx", "reference"))
  parser.add_argument("--frame-steps", type=int, default=50,
                      help="trajectory steps between filmstrip frames (control steps: "
                      "50 are 1 s of G1's 50 Hz policy, 0.5 s of Oli's 100 Hz one)")
  parser.add_argument("--out", type=pathlib.Path, default=None, help="filmstrip PNG path")
  args = parser.parse_args()
  if args.width <= 0 or args.height <= 0:
    raise SystemExit(f"--width/--height must be > 0, got {args.width}x{args.height}")
  if args.trajectory is not None:
    return filmstrip_main(args)
  mesh_dirs = parse_mesh_dirs(args.mesh_dir)
  args.out_dir.mkdir(parents=True, exist_ok=True)
  failed = []
  for name in args.robots:
    try:
      robot = importlib.import_module(f"robots.{name}")
    except ImportError as e:
      print(f"{name}: skipped, robots/{name} is not importable ({e})", file=sys.stderr)
      failed.append(name)
      continue
    mesh_dir = mesh_dirs.get(name)
    model = robot.load_model(mesh_dir=mesh_dir) if mesh_dir else robot.load_model()
    image = render_stand(model, robot.SPEC.stand_keyframe, robot.SPEC.root_body,
                         args.width, args.height, meshes_only=bool(mesh_dir))
    path = args.out_dir / f"{name}_stand.png"
    plt.imsave(path, image)
    print(f"{name}: wrote {path} ({'meshes' if mesh_dir else 'primitive geoms'})")
  return 1 if failed else 0


if __name__ == "__main__":
  raise SystemExit(main())
