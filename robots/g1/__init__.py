"""Unitree G1 (29 DoF), MJX-ready: `SPEC` and `load_model(mesh_dir=None)`."""

from __future__ import annotations

import os
import pathlib

import mujoco

from robots.g1 import constants
from robots.g1.constants import SCENE_XML, SPEC, STAND_BASE_HEIGHT

__all__ = ["SPEC", "STAND_BASE_HEIGHT", "constants", "load_model", "visual_mesh_files"]

# Meshes that Unitree's MJCF draws on a body besides the body's own (file stem, pos).
_EXTRA_MESHES: dict[str, tuple[tuple[str, tuple[float, float, float]], ...]] = {
    "pelvis": (("pelvis_contour_link", (0.0, 0.0, 0.0)),),
    "torso_link": (("logo_link", (0.0039635, 0.0, -0.054)),
                   ("head_link", (0.0039635, 0.0, -0.054)),
                   ("waist_support_link", (0.0039635, 0.0, -0.054))),
    "left_wrist_yaw_link": (("left_rubber_hand", (0.0415, 0.003, 0.0)),),
    "right_wrist_yaw_link": (("right_rubber_hand", (0.0415, -0.003, 0.0)),),
}
_DARK_MESHES = {"pelvis", "left_hip_pitch_link", "right_hip_pitch_link",
                "left_ankle_roll_link", "right_ankle_roll_link", "logo_link", "head_link"}
_DARK, _LIGHT = (0.2, 0.2, 0.2, 1.0), (0.7, 0.7, 0.7, 1.0)
_MESH_GROUP = 2  # visible by default; collision primitives are group 3


def load_model(mesh_dir: str | os.PathLike | None = None) -> mujoco.MjModel:
  """The G1 scene (robot + flat floor). With `mesh_dir` (a folder holding Unitree's
  G1 STL meshes, e.g. unitree_g1_29dof/meshes), visual-only mesh geoms are added for
  rendering; they never collide and carry no mass, so physics is unchanged."""
  if mesh_dir is None:
    return mujoco.MjModel.from_xml_path(str(SCENE_XML))
  spec = mujoco.MjSpec.from_file(str(SCENE_XML))
  body_names = [b.name for b in spec.bodies if b.name != "world"]
  files = visual_mesh_files(mesh_dir, body_names)
  for body_name in body_names:
    body = spec.body(body_name)
    for stem, pos in ((body_name, (0.0, 0.0, 0.0)),) + _EXTRA_MESHES.get(body_name, ()):
      spec.add_mesh(name=f"{stem}_visual", file=str(files[stem]))
      body.add_geom(name=f"{stem}_visual", type=mujoco.mjtGeom.mjGEOM_MESH,
                    meshname=f"{stem}_visual", pos=pos, contype=0, conaffinity=0,
                    density=0.0, group=_MESH_GROUP,
                    rgba=_DARK if stem in _DARK_MESHES else _LIGHT)
  return spec.compile()


def visual_mesh_files(mesh_dir: str | os.PathLike,
                      body_names: list[str]) -> dict[str, pathlib.Path]:
  """Mesh stem -> file in `mesh_dir` (the stem plus .STL/.stl, any case)."""
  folder = pathlib.Path(mesh_dir).expanduser()
  if not folder.is_dir():
    raise NotADirectoryError(f"load_model: mesh_dir={str(mesh_dir)!r} is not a folder; "
                             "pass the folder of Unitree's G1 STL meshes or None")
  by_stem = {p.stem.lower(): p for p in folder.iterdir() if p.suffix.lower() == ".stl"}
  stems = list(body_names) + [s for extras in _EXTRA_MESHES.values() for s, _ in extras]
  missing = [s for s in stems if s.lower() not in by_stem]
  if missing:
    raise FileNotFoundError(f"load_model: mesh_dir={str(folder)!r} lacks "
                            f"{[s + '.STL' for s in missing]} (Unitree's G1 29-DoF meshes)")
  return {s: by_stem[s.lower()] for s in stems}
