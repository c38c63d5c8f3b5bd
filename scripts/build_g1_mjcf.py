"""Writes robots/g1/g1.xml and robots/g1/scene.xml, the MJX-ready Unitree G1 (29 DoF).

Reads the numbers of Unitree's MJCF (body frames, joint axes and ranges, masses, CoMs,
inertias, armature, effort limits, foot contact spheres) and writes a model of our own
structure: primitive collision geoms used only through explicit contact pairs,
visual-only primitive geoms (no contact, no mass) that draw the links without meshes,
position actuators holding the PD gains of robots/g1/constants.py at physics rate,
IMU and foot-touch sensors, and a `stand` keyframe whose pelvis height puts the feet
on the floor (computed here by forward kinematics).

Usage: python scripts/build_g1_mjcf.py [--vendor PATH/g1_29dof.xml]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from robots.g1 import constants as g1  # noqa: E402

DEFAULT_VENDOR_XML = REPO_ROOT.parent / "shared/robots/unitree_g1_29dof/g1_29dof.xml"

# Simulation options: the paper's tasks run the PD at physics rate; Euler with few
# solver iterations keeps MJX fast (tasks may override timestep/iterations).
TIMESTEP = g1.PHYSICS_DT
SOLVER_ITERATIONS = 5
LINESEARCH_ITERATIONS = 8

# Passive joint terms. Unitree's MJCF viscous damping (N m s/rad) is kept: it is linear
# and free in MJX. Its dry friction (frictionloss 0.2 / 0.1 N m) is left out: the
# training setup the gains come from (unitree_rl_lab) has none, each frictionloss adds a
# constraint row to the solver, and with the few solver iterations used here dry
# friction does not converge, so MJX (float32) and MuJoCo drift apart (3e-4 rad in
# 100 steps, against 1e-6 rad without it).
JOINT_DAMPING = 0.05

# Unitree's g1_29dof_rev_1_0 URDF, imu_in_pelvis_joint: the pelvis IMU's position in
# the pelvis frame (no rotation). The MJCF's own `imu` site sits at the pelvis origin;
# only the accelerometer reading differs between the two.
IMU_POS_IN_PELVIS = (0.04525, 0.0, -0.08339)

# Self-collision capsules (left side; the right side mirrors y): body, geom, fromto, r.
SELF_COLLISION_CAPSULES = (
    ("hip_yaw_link", "thigh", (0.0, 0.0, -0.04, -0.07, 0.0, -0.15), 0.05),
    ("knee_link", "shin", (0.01, 0.0, -0.06, 0.0, 0.0, -0.25), 0.04),
    ("ankle_roll_link", "foot", (-0.035, 0.0, -0.01, 0.11, 0.0, -0.01), 0.025),
    ("wrist_yaw_link", "hand", (0.075, -0.0115, 0.01, 0.14, -0.0115, 0.01), 0.035),
)
SELF_COLLISION_PAIRS = (
    ("left_foot", "right_foot"), ("left_shin", "right_shin"),
    ("left_foot", "right_shin"), ("right_foot", "left_shin"),
    ("left_thigh", "right_thigh"),
    ("left_hand", "left_thigh"), ("right_hand", "right_thigh"),
)
# Site whose volume catches the sole contacts of one foot (touch sensor), foot frame.
SOLE_SITE_POS = (0.035, 0.0, -0.03)
SOLE_SITE_SIZE = (0.1, 0.045, 0.015)

# Visual-only primitives, group 2 (drawn by default), sized from the link frames and the
# extents of Unitree's meshes so the meshless model reads as a humanoid. They never
# collide and carry no mass (density 0, every body has an explicit <inertial>);
# build_mjcf checks that body masses and inertias are the same with and without them.
# Collision geoms stay in group 3, dark and semi-transparent, mostly inside these.
VISUAL_GROUP = 2
VISUAL_RGBA = {"light": "0.7 0.7 0.72 1", "dark": "0.2 0.2 0.22 1"}
COLLISION_RGBA = "0.2 0.2 0.22 0.4"
# Body (side-free link name; left-side numbers, the right side mirrors y) -> geoms as
# (tone, type, attributes). A "bone" is a capsule from the body origin to its only
# child body's origin, of the given radius.
VISUAL_GEOMS = {
    "pelvis": (
        ("light", "box", {"pos": (0.0015, 0.0, -0.09), "size": (0.06, 0.068, 0.062)}),
        ("dark", "box", {"pos": (0.0, 0.0, -0.02), "size": (0.045, 0.055, 0.025)}),
    ),
    "waist_yaw_link": (("dark", "bone", {"radius": 0.04}),),
    "waist_roll_link": (("dark", "sphere", {"pos": (0.0, 0.0, 0.01), "size": (0.028,)}),),
    "torso_link": (
        ("light", "box", {"pos": (0.0085, 0.0, 0.15), "size": (0.068, 0.09, 0.13)}),
        ("dark", "box", {"pos": (0.006, 0.0, 0.2175), "size": (0.072, 0.075, 0.0145)}),
        ("dark", "box", {"pos": (0.0045, 0.0, -0.022), "size": (0.058, 0.067, 0.02)}),
        ("dark", "capsule", {"fromto": (0.005, 0.0, 0.27, 0.005, 0.0, 0.31),
                             "size": (0.03,)}),
        ("light", "ellipsoid", {"pos": (0.008, 0.0, 0.385), "size": (0.07, 0.075, 0.09)}),
        ("dark", "ellipsoid", {"pos": (0.04, 0.0, 0.39), "size": (0.042, 0.06, 0.05)}),
    ),
    "hip_pitch_link": (("dark", "bone", {"radius": 0.042}),),
    "hip_roll_link": (("light", "bone", {"radius": 0.045}),),
    "hip_yaw_link": (("light", "bone", {"radius": 0.068}),),
    "knee_link": (("light", "bone", {"radius": 0.05}),),
    "ankle_pitch_link": (("dark", "sphere", {"pos": (0.0, 0.0, 0.0), "size": (0.025,)}),),
    "ankle_roll_link": (
        ("dark", "box", {"pos": (0.038, 0.0, -0.0085), "size": (0.104, 0.038, 0.0255)}),
    ),
    "shoulder_pitch_link": (("dark", "bone", {"radius": 0.039}),),
    "shoulder_roll_link": (("light", "bone", {"radius": 0.035}),),
    "shoulder_yaw_link": (("light", "bone", {"radius": 0.033}),),
    "elbow_link": (
        ("dark", "sphere", {"pos": (0.0, 0.0, 0.0), "size": (0.034,)}),
        ("light", "bone", {"radius": 0.03}),
    ),
    "wrist_roll_link": (("light", "bone", {"radius": 0.028}),),
    "wrist_pitch_link": (("dark", "bone", {"radius": 0.028}),),
    "wrist_yaw_link": (
        ("light", "capsule", {"fromto": (0.0, 0.0, 0.0, 0.04, 0.0, 0.0), "size": (0.028,)}),
        ("dark", "box", {"pos": (0.1, -0.0115, 0.01), "size": (0.06, 0.036, 0.045)}),
    ),
}


def fmt(values) -> str:
  """Shortest text that parses back to the same float64 numbers the vendor wrote."""
  arr = np.atleast_1d(np.asarray(values, dtype=float))
  return " ".join(f"{v:.9g}" if v != 0 else "0" for v in arr)


def is_identity_quat(q) -> bool:
  return np.allclose(q, (1.0, 0.0, 0.0, 0.0), atol=0.0)


def vendor_foot_spheres(vendor: mujoco.MjSpec, body: str) -> list[tuple[np.ndarray, float]]:
  spheres = [(np.array(g.pos), float(g.size[0])) for g in vendor.body(body).geoms
             if g.type == mujoco.mjtGeom.mjGEOM_SPHERE]
  if len(spheres) != 4:
    raise ValueError(f"vendor body {body!r}: expected 4 foot contact spheres, found "
                     f"{len(spheres)}")
  return spheres


def sphere_name(side: str, pos: np.ndarray) -> str:
  """left/right foot sphere names: heel or toe, inner (toward the other foot) or outer."""
  end = "toe" if pos[0] > 0 else "heel"
  outward = pos[1] > 0 if side == "left" else pos[1] < 0
  return f"{side}_foot_{end}_{'outer' if outward else 'inner'}"


def check_vendor_joint(joint: mujoco.MjsJoint, kind: str) -> None:
  """The constants module repeats Unitree's ranges, effort limits and armature; fail on
  drift."""
  expected_range = g1.JOINT_RANGE[g1.JOINT_NAMES.index(joint.name)]
  if not np.allclose(joint.range, expected_range):
    raise ValueError(f"{joint.name}: vendor range {joint.range} != constants.JOINT_RANGE "
                     f"{expected_range}")
  limit = g1.TORQUE_LIMITS[kind]
  if not np.allclose(joint.actfrcrange, (-limit, limit)):
    raise ValueError(f"{joint.name}: vendor actuatorfrcrange {joint.actfrcrange} != "
                     f"constants.TORQUE_LIMITS[{kind!r}] = {limit}")
  if not np.isclose(joint.armature, g1.ARMATURE):
    raise ValueError(f"{joint.name}: vendor armature {joint.armature} != "
                     f"constants.ARMATURE = {g1.ARMATURE}")


def add_defaults(root: ET.Element) -> None:
  default = ET.SubElement(root, "default")
  base = ET.SubElement(default, "default", {"class": "g1"})
  ET.SubElement(base, "joint", {"damping": fmt(JOINT_DAMPING), "armature": fmt(g1.ARMATURE)})
  # Geoms never collide unless a <pair> names them; mass comes from <inertial> only.
  ET.SubElement(base, "geom", {"contype": "0", "conaffinity": "0", "density": "0",
                               "group": "3", "rgba": COLLISION_RGBA})
  for tone, rgba in VISUAL_RGBA.items():
    visual = ET.SubElement(base, "default", {"class": f"visual_{tone}"})
    ET.SubElement(visual, "geom", {"group": str(VISUAL_GROUP), "rgba": rgba})
  ET.SubElement(base, "site", {"group": "5", "rgba": "1 0 0 0.3"})
  # ctrl is the joint target q_des; it is clipped to the joint's range.
  ET.SubElement(base, "position", {"inheritrange": "1", "forcelimited": "true"})
  for kind, (kp, kd) in g1.PD_GAINS.items():
    cls = ET.SubElement(base, "default", {"class": kind})
    limit = g1.TORQUE_LIMITS[kind]
    ET.SubElement(cls, "position", {"kp": fmt(kp), "kv": fmt(kd),
                                    "forcerange": fmt((-limit, limit))})
  foot = ET.SubElement(base, "default", {"class": "foot_contact"})
  ET.SubElement(foot, "geom", {"type": "sphere", "group": "3", "condim": "3",
                               "rgba": "0.8 0.2 0.2 1"})


def add_body(parent_el: ET.Element, body: mujoco.MjsBody, vendor: mujoco.MjSpec,
             joint_order: list[str], with_visuals: bool) -> None:
  attrs = {"name": body.name, "pos": fmt(body.pos)}
  if not is_identity_quat(body.quat):
    attrs["quat"] = fmt(body.quat)
  if body.name == g1.ROOT_BODY:
    attrs["childclass"] = "g1"
  el = ET.SubElement(parent_el, "body", attrs)
  if not body.explicitinertial:
    raise ValueError(f"vendor body {body.name!r} has no explicit <inertial>")
  ET.SubElement(el, "inertial", {"pos": fmt(body.ipos), "quat": fmt(body.iquat),
                                 "mass": fmt(body.mass), "diaginertia": fmt(body.inertia)})
  for joint in body.joints:
    if joint.type == mujoco.mjtJoint.mjJNT_FREE:
      ET.SubElement(el, "freejoint", {"name": joint.name})
      continue
    kind = g1.side_free_kind(joint.name)
    check_vendor_joint(joint, kind)
    ET.SubElement(el, "joint", {"name": joint.name, "class": kind, "axis": fmt(joint.axis),
                                "range": fmt(joint.range)})
    joint_order.append(joint.name)
  add_body_extras(el, body.name, vendor)
  if with_visuals:
    add_visual_geoms(el, body)
  for child in body.bodies:
    add_body(el, child, vendor, joint_order, with_visuals)


def add_visual_geoms(el: ET.Element, body: mujoco.MjsBody) -> None:
  """The visual-only primitives of VISUAL_GEOMS for one body (mirrored on the right)."""
  side, _, link = body.name.partition("_")
  if side not in ("left", "right"):
    link = body.name
  if link not in VISUAL_GEOMS:
    raise ValueError(f"body {body.name!r}: no entry {link!r} in VISUAL_GEOMS")
  flip = np.array([1.0, -1.0 if side == "right" else 1.0, 1.0] * 2)
  for tone, kind, params in VISUAL_GEOMS[link]:
    attrs = {"class": f"visual_{tone}"}
    if kind == "bone":
      attrs.update(type="capsule", fromto=fmt(bone_fromto(body)), size=fmt(params["radius"]))
    else:
      attrs["type"] = kind
      for key, value in params.items():
        value = np.asarray(value, dtype=float)
        attrs[key] = fmt(value * flip[:value.size] if key in ("pos", "fromto") else value)
    ET.SubElement(el, "geom", attrs)


def bone_fromto(body: mujoco.MjsBody) -> np.ndarray:
  """Segment from a body's origin to its only child's origin (its frame)."""
  children = list(body.bodies)
  if len(children) != 1 or np.linalg.norm(children[0].pos) < 1e-3:
    raise ValueError(f"VISUAL_GEOMS: body {body.name!r} needs exactly one child at a "
                     f"distance > 1 mm for a bone, has {[c.name for c in children]}")
  return np.concatenate([np.zeros(3), children[0].pos])


def add_body_extras(el: ET.Element, body: str, vendor: mujoco.MjSpec) -> None:
  """Sites, foot contact spheres and self-collision capsules of one body."""
  if body == g1.ROOT_BODY:
    ET.SubElement(el, "site", {"name": g1.IMU_SITE, "pos": fmt(IMU_POS_IN_PELVIS),
                               "size": "0.01"})
  side, _, link = body.partition("_")
  if side not in ("left", "right"):
    return
  mirror = np.array([1.0, 1.0 if side == "left" else -1.0, 1.0] * 2)
  if body in g1.FEET_BODIES:
    for pos, radius in vendor_foot_spheres(vendor, body):
      ET.SubElement(el, "geom", {"name": sphere_name(side, pos), "class": "foot_contact",
                                 "pos": fmt(pos), "size": fmt(radius)})
    ET.SubElement(el, "site", {"name": g1.FEET_SITES[g1.FEET_BODIES.index(body)],
                               "type": "box",
                               "pos": fmt(SOLE_SITE_POS), "size": fmt(SOLE_SITE_SIZE)})
  for capsule_link, name, fromto, radius in SELF_COLLISION_CAPSULES:
    if link == capsule_link:
      ET.SubElement(el, "geom", {"name": f"{side}_{name}", "type": "capsule",
                                 "fromto": fmt(np.array(fromto) * mirror),
                                 "size": fmt(radius)})


def add_actuators_sensors(root: ET.Element) -> None:
  contact = ET.SubElement(root, "contact")
  for a, b in SELF_COLLISION_PAIRS:
    ET.SubElement(contact, "pair", {"geom1": a, "geom2": b, "condim": "1"})
  actuator = ET.SubElement(root, "actuator")
  for name in g1.JOINT_NAMES:
    ET.SubElement(actuator, "position", {"name": name.removesuffix("_joint"), "joint": name,
                                         "class": g1.side_free_kind(name)})
  sensor = ET.SubElement(root, "sensor")
  ET.SubElement(sensor, "gyro", {"name": g1.GYRO_SENSOR, "site": g1.IMU_SITE})
  ET.SubElement(sensor, "accelerometer", {"name": g1.ACCELEROMETER_SENSOR,
                                          "site": g1.IMU_SITE})
  ET.SubElement(sensor, "framequat", {"name": g1.ORIENTATION_SENSOR, "objtype": "site",
                                      "objname": g1.IMU_SITE})
  ET.SubElement(sensor, "velocimeter", {"name": g1.LINVEL_SENSOR, "site": g1.IMU_SITE})
  for site, name in zip(g1.FEET_SITES, g1.FOOT_CONTACT_SENSORS):
    ET.SubElement(sensor, "touch", {"name": name, "site": site})


def build_robot(vendor: mujoco.MjSpec, with_visuals: bool = True) -> ET.Element:
  root = ET.Element("mujoco", {"model": "g1_29dof"})
  root.append(ET.Comment(
      " Unitree G1 29-DoF for MJX, written by scripts/build_g1_mjcf.py from the numbers of"
      " Unitree's g1_29dof.xml. PD gains, stand pose and action scale: unitree_rl_lab"
      " UNITREE_G1_29DOF_CFG (see robots/g1/constants.py). Do not edit by hand. "))
  ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true"})
  option = ET.SubElement(root, "option", {
      "timestep": fmt(TIMESTEP), "integrator": "Euler",
      "iterations": str(SOLVER_ITERATIONS), "ls_iterations": str(LINESEARCH_ITERATIONS)})
  ET.SubElement(option, "flag", {"eulerdamp": "disable"})
  add_defaults(root)
  worldbody = ET.SubElement(root, "worldbody")
  joint_order: list[str] = []
  add_body(worldbody, vendor.body(g1.ROOT_BODY), vendor, joint_order, with_visuals)
  if tuple(joint_order) != g1.JOINT_NAMES:
    raise ValueError(f"vendor joint tree order {joint_order} != constants.JOINT_NAMES")
  add_actuators_sensors(root)
  return root


def stand_height(robot_xml: str) -> float:
  """Pelvis height that puts the lowest sole sphere on z = 0 in the stand pose."""
  model = mujoco.MjModel.from_xml_string(robot_xml)
  data = mujoco.MjData(model)
  data.qpos[:7] = (0, 0, 0, 1, 0, 0, 0)
  data.qpos[7:] = g1.DEFAULT_JOINT_POS
  mujoco.mj_kinematics(model, data)
  feet = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in g1.FEET_BODIES}
  bottoms = [data.geom_xpos[i, 2] - model.geom_size[i, 0] for i in range(model.ngeom)
             if model.geom_bodyid[i] in feet and model.geom_group[i] != VISUAL_GROUP
             and model.geom_type[i] == mujoco.mjtGeom.mjGEOM_SPHERE]
  return -min(bottoms)


def add_keyframe(root: ET.Element, height: float) -> None:
  keyframe = ET.SubElement(root, "keyframe")
  qpos = np.concatenate([[0.0, 0.0, height, 1.0, 0.0, 0.0, 0.0],
                         g1.DEFAULT_JOINT_POS])
  ET.SubElement(keyframe, "key", {"name": g1.STAND_KEYFRAME, "qpos": fmt(qpos),
                                  "ctrl": fmt(g1.DEFAULT_JOINT_POS)})


def build_scene(sphere_names: list[str]) -> ET.Element:
  root = ET.Element("mujoco", {"model": "g1_29dof scene"})
  root.append(ET.Comment(" Written by scripts/build_g1_mjcf.py: G1 on a flat floor. "))
  ET.SubElement(root, "include", {"file": g1.ROBOT_XML.name})
  ET.SubElement(root, "statistic", {"center": "0 0 0.6", "extent": "1.6"})
  visual = ET.SubElement(root, "visual")
  ET.SubElement(visual, "headlight", {"diffuse": "0.6 0.6 0.6", "ambient": "0.3 0.3 0.3",
                                      "specular": "0 0 0"})
  ET.SubElement(visual, "global", {"azimuth": "150", "elevation": "-20",
                                   "offwidth": "1280", "offheight": "960"})
  asset = ET.SubElement(root, "asset")
  ET.SubElement(asset, "texture", {"name": "sky", "type": "skybox", "builtin": "gradient",
                                   "rgb1": "0.55 0.7 0.85", "rgb2": "0.1 0.15 0.2",
                                   "width": "512", "height": "3072"})
  ET.SubElement(asset, "texture", {"name": "grid", "type": "2d", "builtin": "checker",
                                   "rgb1": "0.25 0.3 0.35", "rgb2": "0.15 0.2 0.25",
                                   "mark": "edge", "markrgb": "0.7 0.7 0.7",
                                   "width": "300", "height": "300"})
  ET.SubElement(asset, "material", {"name": "grid", "texture": "grid", "texrepeat": "4 4",
                                    "texuniform": "true", "reflectance": "0.1"})
  worldbody = ET.SubElement(root, "worldbody")
  ET.SubElement(worldbody, "light", {"name": "sun", "pos": "0 0 4", "dir": "0 0 -1",
                                     "directional": "true", "castshadow": "true"})
  ET.SubElement(worldbody, "geom", {"name": g1.FLOOR_GEOM, "type": "plane", "size": "0 0 0.05",
                                    "material": "grid", "contype": "0", "conaffinity": "0"})
  contact = ET.SubElement(root, "contact")
  for name in sphere_names:
    ET.SubElement(contact, "pair", {"geom1": name, "geom2": g1.FLOOR_GEOM, "condim": "3"})
  return root


def to_text(root: ET.Element) -> str:
  ET.indent(root, space="  ")
  return ET.tostring(root, encoding="unicode") + "\n"


def check_visuals_are_massless(robot_xml: str, collision_only_xml: str) -> None:
  """The visual geoms must leave every body's mass, CoM and inertia as they are."""
  with_visuals = mujoco.MjModel.from_xml_string(robot_xml)
  without = mujoco.MjModel.from_xml_string(collision_only_xml)
  for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
    if not np.array_equal(getattr(with_visuals, field), getattr(without, field)):
      raise ValueError(f"visual geoms change {field}: check VISUAL_GEOMS and the "
                       "density 0 / explicit <inertial> of every body")


def build_mjcf(vendor_xml: pathlib.Path) -> tuple[str, str, float]:
  """(robot MJCF text, scene MJCF text, stand pelvis height) from Unitree's MJCF."""
  vendor = mujoco.MjSpec.from_file(str(vendor_xml))
  robot = build_robot(vendor)
  check_visuals_are_massless(to_text(robot), to_text(build_robot(vendor, with_visuals=False)))
  height = round(stand_height(to_text(robot)), 6)
  add_keyframe(robot, height)
  spheres = [sphere_name(side, pos) for side, body in zip(("left", "right"), g1.FEET_BODIES)
             for pos, _ in vendor_foot_spheres(vendor, body)]
  if sorted(spheres) != sorted(sum(g1.FOOT_CONTACT_GEOMS, ())):
    raise ValueError(f"foot sphere names {spheres} != constants.FOOT_CONTACT_GEOMS")
  return to_text(robot), to_text(build_scene(spheres)), height


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--vendor", type=pathlib.Path, default=DEFAULT_VENDOR_XML,
                      help="Unitree's g1_29dof.xml")
  args = parser.parse_args()
  if not args.vendor.is_file():
    raise SystemExit(f"--vendor: {args.vendor} is not a file (Unitree's g1_29dof.xml)")
  robot_xml, scene_xml, height = build_mjcf(args.vendor)
  g1.ROBOT_XML.write_text(robot_xml)
  g1.SCENE_XML.write_text(scene_xml)
  print(f"wrote {g1.ROBOT_XML} and {g1.SCENE_XML}; stand pelvis height {height:.6f} m")
  if abs(height - g1.STAND_BASE_HEIGHT) > 1e-9:
    print(f"constants.STAND_BASE_HEIGHT is {g1.STAND_BASE_HEIGHT}: set it to {height}",
          file=sys.stderr)
    raise SystemExit(1)


if __name__ == "__main__":
  main()
