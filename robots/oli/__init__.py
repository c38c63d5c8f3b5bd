"""LimX Oli (HU_D04_01): the project's serial-chain MJCF (31 actuated DoF) and its
constants. `load_model()` gives the scene (robot + flat floor); environments read
numbers and names from `SPEC` and `robots.oli.constants`."""

from __future__ import annotations

import os
import pathlib

import mujoco

from robots.oli import constants
from robots.oli.constants import SPEC

__all__ = ["SPEC", "constants", "load_model", "load_spec"]

MESH_RGBA = (0.753, 0.753, 0.753, 1.0)   # URDF <material> colour of every link
MESH_GROUP = 1                           # visual meshes; primitives use groups 0, 2, 3


def load_spec(mesh_dir: str | os.PathLike | None = None) -> mujoco.MjSpec:
  """The scene as an editable MjSpec; with `mesh_dir`, plus visual-only meshes."""
  spec = mujoco.MjSpec.from_file(str(constants.SCENE_XML))
  if mesh_dir is not None:
    add_visual_meshes(spec, mesh_dir)
  return spec


def load_model(mesh_dir: str | os.PathLike | None = None) -> mujoco.MjModel:
  """Compiled scene: Oli on a flat floor, primitive geoms only.

  mesh_dir: optional folder with the STL meshes of LimX's description package
  (HU_D04_description/meshes/HU_D04_01). Its meshes are added as visual geoms (group 1,
  contype = conaffinity = 0, no mass), so physics is unchanged; for rendering only.
  """
  if mesh_dir is None:
    return mujoco.MjModel.from_xml_path(str(constants.SCENE_XML))
  return load_spec(mesh_dir).compile()


def add_visual_meshes(spec: mujoco.MjSpec, mesh_dir: str | os.PathLike) -> None:
  """Adds one visual mesh geom per link (constants.MESH_FILES) to `spec`, in place."""
  folder = pathlib.Path(mesh_dir).expanduser()
  if not folder.is_dir():
    raise ValueError(f"load_model: mesh_dir={str(mesh_dir)!r} is not a directory; "
                     "expected the folder of LimX's HU_D04_01 *.STL meshes")
  missing = sorted(f for f in constants.MESH_FILES.values() if not (folder / f).is_file())
  if missing:
    raise FileNotFoundError(f"load_model: mesh_dir={str(folder)!r} lacks {missing}")
  for body_name, file_name in constants.MESH_FILES.items():
    body = spec.body(body_name)
    if body is None:
      raise KeyError(f"load_model: body {body_name!r} (constants.MESH_FILES) is not in "
                     f"{constants.ROBOT_XML.name}")
    mesh_name = f"{body_name}_visual"
    spec.add_mesh(name=mesh_name, file=str((folder / file_name).resolve()))
    body.add_geom(name=mesh_name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name,
                  contype=0, conaffinity=0, group=MESH_GROUP, density=0.0,
                  rgba=MESH_RGBA)
