"""Renders each robot model in its `stand` keyframe to docs/<robot>_stand.png, headless.

Offscreen OpenGL: MUJOCO_GL=egl (the default set here) works on CPU-only Linux through
Mesa's software EGL; set MUJOCO_GL=osmesa where only OSMesa is installed.

Usage (from the repository root):
  python scripts/render_robots.py                       # every robot, primitive geoms
  python scripts/render_robots.py --robots oli
  python scripts/render_robots.py --mesh-dir oli=/path/to/HU_D04_description/meshes/HU_D04_01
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

ROBOTS = ("oli", "g1")
# Geom groups drawn: 0-3 hold every geom of both models (primitives, collision shapes,
# visual meshes); with meshes, the robot's other geoms are made transparent instead.
GEOM_GROUPS = (0, 1, 2, 3)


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
  mujoco.mj_forward(model, data)
  model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
  model.vis.global_.offheight = max(model.vis.global_.offheight, height)
  camera = mujoco.MjvCamera()
  camera.type = mujoco.mjtCamera.mjCAMERA_FREE
  root = data.xpos[model.body(root_body).id]
  # The pelvis stands at about half the robot's height: frame the whole body around it.
  camera.lookat[:] = (root[0], root[1], 0.85 * root[2])
  camera.distance = 2.9 * root[2]
  camera.azimuth = 150.0
  camera.elevation = -12.0
  if meshes_only:
    primitives = (model.geom_type != mujoco.mjtGeom.mjGEOM_MESH) & (model.geom_bodyid != 0)
    model.geom_rgba[primitives, 3] = 0.0
  option = mujoco.MjvOption()
  option.geomgroup[:] = 0
  for g in GEOM_GROUPS:
    option.geomgroup[g] = 1
  with mujoco.Renderer(model, height=height, width=width) as renderer:
    renderer.update_scene(data, camera=camera, scene_option=option)
    return renderer.render()


def main() -> int:
  parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
  parser.add_argument("--mesh-dir", action="append", default=[], metavar="ROBOT=PATH",
                      help="vendor mesh folder for a robot's visual meshes")
  parser.add_argument("--out-dir", type=pathlib.Path, default=REPO_ROOT / "docs")
  parser.add_argument("--width", type=int, default=640)
  parser.add_argument("--height", type=int, default=800)
  args = parser.parse_args()
  if args.width <= 0 or args.height <= 0:
    raise SystemExit(f"--width/--height must be > 0, got {args.width}x{args.height}")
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
