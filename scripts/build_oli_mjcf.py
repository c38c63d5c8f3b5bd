"""Writes robots/oli/oli.xml, the project's serial-chain MJCF of LimX Oli (HU_D04_01),
from the numbers of LimX's URDF and SRDF.

Why a generator: the URDF is the kinematic and inertial truth (31 revolute joints in a
serial chain); transcribing its 43 links by hand invites typos, and merging the
zero-DoF hand/foot frames into their parents needs the parallel-axis theorem. The
gains, torque limits and default pose come from robots/oli/constants.py (deploy YAML
numbers), so the XML and the environments cannot disagree.

What it writes: a free-floating `base_link`, the URDF's link frames, joint axes, ranges,
masses, centres of mass and full inertias; joint armature = SRDF rotor inertia x gear
ratio^2; the URDF's fixed frames become sites (their 1 g links merged into the parent);
primitive geoms only (URDF foot boxes, capsules for leg self-collision, visual-only
shapes sized to LimX's mesh bounding boxes), all with contype = conaffinity = 0, the
contacts being explicit <pair>s; one <position> actuator per joint in deploy order
(kp, kv = deploy kp, kd; forcerange = deploy torque limit); IMU sensors; a `stand`
keyframe whose pelvis height puts the lowest sole corner on z = 0.

Usage (from the repository root):
  python scripts/build_oli_mjcf.py                 # writes robots/oli/oli.xml
  python scripts/build_oli_mjcf.py --check         # fails if the committed file differs
  python scripts/build_oli_mjcf.py --urdf PATH --srdf PATH
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from robots.oli import constants  # noqa: E402

VENDOR_DIR = REPO_ROOT.parent / "shared" / "robots" / "limx_oli_HU_D04_01"
DEFAULT_URDF = VENDOR_DIR / "HU_D04_01.urdf"
DEFAULT_SRDF = VENDOR_DIR / "HU_D04_01.srdf"

GREY = "0.753 0.753 0.753 1"    # URDF <material> colour of every link
DARK = "0.2 0.2 0.22 1"

# Pair contact parameters. Floor-foot: condim 3 (sliding friction only), friction 1.0
# (rubber sole on a floor; LimX's MJCF uses 1.0 too). Self-collision: condim 1
# (frictionless), enough to keep legs from passing through each other and cheapest.
FLOOR_FRICTION = "1 1 0.005 0.0001 0.0001"

# Solver caps: MJX runs the solver loop for the batch's slowest member, so keep them low;
# 10 Newton iterations converge for this contact set (tests compare with MuJoCo).
SOLVER_ITERATIONS = 10
SOLVER_LS_ITERATIONS = 20


@dataclasses.dataclass
class Inertial:
  mass: float
  com: np.ndarray        # (3,) in the link frame
  inertia: np.ndarray    # (3, 3) about the com, link axes


@dataclasses.dataclass
class Joint:
  name: str
  kind: str
  parent: str
  child: str
  pos: np.ndarray
  rot: np.ndarray        # (3, 3) child frame in parent frame
  axis: np.ndarray
  lower: float
  upper: float


def rpy_to_matrix(rpy) -> np.ndarray:
  """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
  r, p, y = rpy
  cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
  rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
  ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
  rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
  return rz @ ry @ rx


def _floats(text: str | None, n: int = 3) -> np.ndarray:
  values = np.array([float(v) for v in (text or " ".join(["0"] * n)).split()])
  if values.shape != (n,):
    raise ValueError(f"expected {n} numbers, got {text!r}")
  return values


def _origin(element) -> tuple[np.ndarray, np.ndarray]:
  origin = element.find("origin")
  if origin is None:
    return np.zeros(3), np.eye(3)
  return _floats(origin.get("xyz")), rpy_to_matrix(_floats(origin.get("rpy")))


def parse_urdf(path: pathlib.Path) -> tuple[dict[str, Inertial], list[Joint]]:
  root = ET.parse(path).getroot()
  links = {}
  for link in root.findall("link"):
    inertial = link.find("inertial")
    if inertial is None:
      raise ValueError(f"{path}: link {link.get('name')!r} has no <inertial>")
    com, rot = _origin(inertial)
    i = inertial.find("inertia").attrib
    tensor = np.array([[i["ixx"], i["ixy"], i["ixz"]],
                       [i["ixy"], i["iyy"], i["iyz"]],
                       [i["ixz"], i["iyz"], i["izz"]]], dtype=np.float64)
    links[link.get("name")] = Inertial(
        mass=float(inertial.find("mass").get("value")), com=com,
        inertia=rot @ tensor @ rot.T)
  joints = []
  for joint in root.findall("joint"):
    pos, rot = _origin(joint)
    axis = joint.find("axis")
    limit = joint.find("limit")
    joints.append(Joint(
        name=joint.get("name"), kind=joint.get("type"),
        parent=joint.find("parent").get("link"), child=joint.find("child").get("link"),
        pos=pos, rot=rot,
        axis=_floats(axis.get("xyz")) if axis is not None else np.array([1.0, 0, 0]),
        lower=float(limit.get("lower", 0)) if limit is not None else 0.0,
        upper=float(limit.get("upper", 0)) if limit is not None else 0.0))
  return links, joints


def parse_armature(path: pathlib.Path) -> dict[str, float]:
  """SRDF <rotor_params>: reflected rotor inertia = rotor inertia ("mass") x gear^2."""
  root = ET.parse(path).getroot()
  return {j.get("name"): float(j.get("mass")) * float(j.get("gear_ratio")) ** 2
          for j in root.iter("joint") if j.get("gear_ratio") is not None}


def merge_inertial(parent: Inertial, child: Inertial, pos: np.ndarray,
                   rot: np.ndarray) -> Inertial:
  """Adds a rigidly attached child (frame at pos/rot in the parent) to the parent."""
  child_com = pos + rot @ child.com
  child_inertia = rot @ child.inertia @ rot.T
  mass = parent.mass + child.mass
  com = (parent.mass * parent.com + child.mass * child_com) / mass
  inertia = np.zeros((3, 3))
  for m, c, i in ((parent.mass, parent.com, parent.inertia),
                  (child.mass, child_com, child_inertia)):
    d = c - com
    inertia += i + m * (d @ d * np.eye(3) - np.outer(d, d))
  return Inertial(mass, com, inertia)


def fmt(*values) -> str:
  """Short, exact-enough text for MJCF numbers (10 significant digits, no '-0')."""
  out = []
  for v in np.ravel(np.asarray(values, dtype=np.float64)):
    s = f"{v:.10g}"
    out.append("0" if s in ("-0", "0") else s)
  return " ".join(out)


def mirror(y_sign: float, *xyz: float) -> str:
  x, y, z = xyz
  return fmt(x, y_sign * y, z)


def primitive_geoms(link: str) -> list[dict[str, str]]:
  """Geoms of one link, in its frame. Collision shapes: the URDF's foot box and capsules
  where the legs could pass through each other; visual shapes sized to the bounding
  boxes of LimX's link meshes (metres, link frame)."""
  side = -1.0 if link.startswith("right_") else 1.0
  prefix = "left" if side > 0 else "right"
  part = link.removeprefix(f"{prefix}_").removesuffix("_link")
  capsule = lambda a, b, r: dict(type="capsule", fromto=f"{mirror(side, *a)} {mirror(side, *b)}",
                                 size=fmt(r))
  table = {
      # pelvis block: mesh x -0.101..0.075, y +-0.145, z -0.029..0.109
      "base_link": [dict(type="box", pos="-0.013 0 0.04", size="0.085 0.12 0.065")],
      "hip_pitch": [capsule((0, 0, 0), (-0.01, 0.00166, -0.092), 0.045)],
      "hip_roll": [capsule((0, 0, 0), (0, 0, -0.1774), 0.05)],
      # thigh, mesh x -0.056..0.078, y +-0.057: leg self-collision
      "hip_yaw": [dict(name=f"{prefix}_thigh", cls="collision",
                       **capsule((0.01, 0, -0.01), (0.01, 0, -0.17), 0.058))],
      # shin, mesh x -0.056..0.058, y +-0.05: leg self-collision
      "knee": [dict(name=f"{prefix}_shin", cls="collision",
                    **capsule((0.005, 0, -0.03), (0.005, 0, -0.33), 0.05))],
      "ankle_pitch": [dict(type="sphere", size="0.016")],
      "ankle_roll": [
          # URDF <collision><box size="0.25 0.094 0.02"> at xyz 0.018 0 -0.0535
          dict(name=f"{prefix}_foot", cls="collision", type="box", pos="0.018 0 -0.0535",
               size="0.125 0.047 0.01", rgba=DARK),
          # inside the foot (mesh x -0.106..0.154): foot-foot and foot-shin collisions
          dict(name=f"{prefix}_foot_capsule", cls="collision_hidden",
               **capsule((-0.07, 0, -0.03), (0.11, 0, -0.03), 0.033)),
          dict(type="box", pos="0.018 0 -0.02", size="0.06 0.04 0.025")],
      "waist_yaw": [dict(type="cylinder", pos="0.012 0 0.037", size="0.065 0.04")],
      "waist_roll": [dict(type="sphere", size="0.02")],
      # torso: mesh x -0.133..0.109, y +-0.161, z -0.02..0.402
      "waist_pitch": [dict(type="box", pos="-0.012 0 0.19", size="0.1 0.115 0.2")],
      "head_yaw": [capsule((0, 0, 0), (0, 0, 0.0395), 0.03)],
      # head: mesh x -0.081..0.085, y +-0.093, z -0.029..0.119
      "head_pitch": [dict(type="ellipsoid", pos="0.002 0 0.045", size="0.083 0.093 0.075")],
      "shoulder_pitch": [capsule((0, 0, 0), (0, 0.055, 0), 0.04)],
      "shoulder_roll": [capsule((0, 0, 0), (0, 0, -0.1306), 0.04)],
      "shoulder_yaw": [capsule((0, 0, 0), (0, 0, -0.1157), 0.042)],
      "elbow": [capsule((0, 0, 0), (0, 0.001, -0.1188), 0.04)],
      "wrist_yaw": [capsule((0, 0, 0), (0, 0, -0.0342), 0.035)],
      "wrist_pitch": [capsule((0, 0, 0), (0, 0, -0.065), 0.03)],
      # hand: mesh z -0.233..0.029
      "wrist_roll": [capsule((0.005, 0, -0.02), (0.005, 0, -0.19), 0.04)],
  }
  key = "base_link" if link == "base_link" else part
  if key not in table:
    raise KeyError(f"no primitive geoms defined for link {link!r}")
  return table[key]


# Self-collision pairs (leg against leg only: the failure mode of walking policies).
SELF_PAIRS = (
    ("left_thigh", "right_thigh"),
    ("left_shin", "right_shin"),
    ("left_foot_capsule", "right_foot_capsule"),
    ("left_shin", "right_foot_capsule"),
    ("left_foot_capsule", "right_shin"),
)


class Builder:
  """Turns the parsed URDF into the MJCF element tree."""

  def __init__(self, links: dict[str, Inertial], joints: list[Joint],
               armature: dict[str, float]):
    self.links = dict(links)
    self.joints = joints
    self.armature = armature
    self.sites: dict[str, list[tuple[str, np.ndarray, np.ndarray]]] = {}
    self.children: dict[str, list[Joint]] = {}
    self._merge_fixed()
    actuated = set(constants.JOINT_NAMES)
    revolute = {j.name for j in joints if j.kind == "revolute"}
    if revolute != actuated:
      raise ValueError(f"URDF revolute joints {sorted(revolute ^ actuated)} differ from "
                       "constants.JOINT_NAMES")
    missing = actuated - set(armature)
    if missing:
      raise ValueError(f"SRDF has no rotor_params for {sorted(missing)}")

  def _merge_fixed(self):
    """Fixed joints: the child link's inertia joins the parent; its frame becomes a site."""
    for j in self.joints:
      if j.kind == "fixed":
        if any(k.parent == j.child for k in self.joints):
          raise ValueError(f"fixed link {j.child!r} has children; not supported")
        child = self.links.pop(j.child)
        self.links[j.parent] = merge_inertial(self.links[j.parent], child, j.pos, j.rot)
        self.sites.setdefault(j.parent, []).append((j.child, j.pos, j.rot))
      elif j.kind == "revolute":
        self.children.setdefault(j.parent, []).append(j)
      else:
        raise ValueError(f"URDF joint {j.name!r} has type {j.kind!r}; expected revolute "
                         "or fixed")
    # Children in deploy order of their subtrees: legs, waist, head, arms.
    order = {n: i for i, n in enumerate(constants.JOINT_NAMES)}

    def first_index(joint: Joint) -> int:
      below = [first_index(k) for k in self.children.get(joint.child, [])]
      return min([order[joint.name], *below])

    for kids in self.children.values():
      kids.sort(key=first_index)

  def mjcf(self, stand_height: float | None, stand_qpos: str | None) -> ET.Element:
    root = ET.Element("mujoco", model="oli")
    root.append(ET.Comment("\n".join([
        " LimX Oli (HU_D04_01) in serial joint space: free-floating base_link, 31 hinges.",
        "  Generated by scripts/build_oli_mjcf.py; do not edit by hand, rerun the script.",
        "  HU_D04_01.urdf: link frames, joint axes and ranges, masses, centres of mass,",
        "    inertias (the 1 g fixed links merged into their parents, their frames sites).",
        "  HU_D04_01.srdf: armature = rotor inertia x gear ratio^2.",
        "  deploy_walk_param.yaml (via robots/oli/constants.py): kp, kd, torque limits,",
        "    default angles (stand keyframe). Geoms: primitives, contacts by <pair> only. "])))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true",
                  inertiafromgeom="false")
    ET.SubElement(root, "option", timestep=fmt(constants.PHYSICS_DT), integrator="Euler",
                  iterations=str(SOLVER_ITERATIONS),
                  ls_iterations=str(SOLVER_LS_ITERATIONS))
    self._defaults(root)
    world = ET.SubElement(root, "worldbody")
    base = ET.SubElement(world, "body", name=constants.ROOT_BODY,
                         pos=fmt(0, 0, stand_height or 1.0), childclass="oli")
    ET.SubElement(base, "freejoint", name=constants.FREE_JOINT)
    self._body_content(base, constants.ROOT_BODY)
    # IMU at the pelvis origin, as in LimX's own MJCF (the URDF has no IMU frame).
    ET.SubElement(base, "site", name=constants.IMU_SITE, pos="0 0 0")
    for joint in self.children[constants.ROOT_BODY]:
      self._body(base, joint)
    contact = ET.SubElement(root, "contact")
    for a, b in SELF_PAIRS:
      ET.SubElement(contact, "pair", name=f"{a}__{b}", geom1=a, geom2=b, condim="1")
    self._actuators(root)
    self._sensors(root)
    if stand_qpos is not None:
      keyframe = ET.SubElement(root, "keyframe")
      ET.SubElement(keyframe, "key", name="stand", qpos=stand_qpos,
                    ctrl=fmt(*constants.DEFAULT_JOINT_POS))
    return root

  def _defaults(self, root: ET.Element):
    default = ET.SubElement(ET.SubElement(root, "default"), "default", {"class": "oli"})
    ET.SubElement(default, "geom", contype="0", conaffinity="0", group="2", rgba=GREY)
    ET.SubElement(default, "site", group="5", size="0.01")
    ET.SubElement(default, "position", ctrllimited="false", forcelimited="true")
    collision = ET.SubElement(default, "default", {"class": "collision"})
    ET.SubElement(collision, "geom", group="0")
    hidden = ET.SubElement(default, "default", {"class": "collision_hidden"})
    ET.SubElement(hidden, "geom", group="3", rgba=DARK)

  def _body_content(self, body: ET.Element, link: str):
    inertial = self.links[link]
    i = inertial.inertia
    ET.SubElement(body, "inertial", pos=fmt(*inertial.com), mass=fmt(inertial.mass),
                  fullinertia=fmt(i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]))
    for geom in primitive_geoms(link):
      attrs = {k: v for k, v in geom.items() if k != "cls"}
      if "cls" in geom:
        attrs["class"] = geom["cls"]
      ET.SubElement(body, "geom", attrs)
    for name, pos, rot in self.sites.get(link, []):
      attrs = dict(name=name, pos=fmt(*pos))
      if not np.allclose(rot, np.eye(3)):
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot.ravel())
        attrs["quat"] = fmt(*quat)
      ET.SubElement(body, "site", attrs)

  def _body(self, parent: ET.Element, joint: Joint):
    attrs = dict(name=joint.child, pos=fmt(*joint.pos))
    if not np.allclose(joint.rot, np.eye(3)):
      quat = np.zeros(4)
      mujoco.mju_mat2Quat(quat, joint.rot.ravel())
      attrs["quat"] = fmt(*quat)
    body = ET.SubElement(parent, "body", attrs)
    ET.SubElement(body, "joint", name=joint.name, axis=fmt(*joint.axis),
                  range=fmt(joint.lower, joint.upper),
                  armature=fmt(self.armature[joint.name]))
    self._body_content(body, joint.child)
    for child in self.children.get(joint.child, []):
      self._body(body, child)

  def _actuators(self, root: ET.Element):
    actuator = ET.SubElement(root, "actuator")
    actuator.append(ET.Comment(
        " Deploy PD at physics rate: ctrl = q_des = action * action_scale + default, "
        "force = kp (q_des - q) - kv qdot, clipped to forcerange (deploy torque limit) "))
    for i, name in enumerate(constants.JOINT_NAMES):
      limit = constants.TORQUE_LIMIT[i]
      ET.SubElement(actuator, "position", name=name.removesuffix("_joint"), joint=name,
                    kp=fmt(constants.KP[i]), kv=fmt(constants.KD[i]),
                    forcerange=fmt(-limit, limit), **{"class": "oli"})

  def _sensors(self, root: ET.Element):
    sensor = ET.SubElement(root, "sensor")
    site = constants.IMU_SITE
    ET.SubElement(sensor, "gyro", name=constants.GYRO_SENSOR, site=site)
    ET.SubElement(sensor, "accelerometer", name=constants.ACCELEROMETER_SENSOR, site=site)
    ET.SubElement(sensor, "framequat", name=constants.ORIENTATION_SENSOR, objtype="site",
                  objname=site)
    ET.SubElement(sensor, "velocimeter", name=constants.LINVEL_SENSOR, site=site)


def _to_text(root: ET.Element) -> str:
  ET.indent(root, space="  ")
  return ET.tostring(root, encoding="unicode") + "\n"


def stand_pose(xml: str) -> tuple[float, np.ndarray]:
  """Pelvis height that puts the lowest foot-box corner on z = 0 at the default angles
  (pelvis level), and the matching qpos."""
  model = mujoco.MjModel.from_xml_string(xml)
  data = mujoco.MjData(model)
  qpos = model.qpos0.copy()
  qpos[:3] = 0.0
  for name, angle in zip(constants.JOINT_NAMES, constants.DEFAULT_JOINT_POS):
    qpos[model.jnt_qposadr[model.joint(name).id]] = angle
  data.qpos[:] = qpos
  mujoco.mj_kinematics(model, data)
  corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
  lowest = np.inf
  for geom in constants.FEET_GEOMS:
    g = model.geom(geom).id
    points = data.geom_xpos[g] + (corners * model.geom_size[g]) @ data.geom_xmat[g].reshape(3, 3).T
    lowest = min(lowest, points[:, 2].min())
  height = round(-lowest, 5)
  qpos[2] = height
  return height, qpos


def build_mjcf(urdf: pathlib.Path, srdf: pathlib.Path) -> tuple[str, float]:
  """The oli.xml text and the stand pelvis height."""
  for label, path in (("--urdf", urdf), ("--srdf", srdf)):
    if not path.is_file():
      raise FileNotFoundError(f"{label}: {path} is not a file")
  links, joints = parse_urdf(urdf)
  builder = Builder(links, joints, parse_armature(srdf))
  draft = _to_text(builder.mjcf(stand_height=None, stand_qpos=None))
  height, qpos = stand_pose(draft)
  return _to_text(builder.mjcf(stand_height=height, stand_qpos=fmt(*qpos))), height


def main() -> int:
  parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  parser.add_argument("--urdf", type=pathlib.Path, default=DEFAULT_URDF)
  parser.add_argument("--srdf", type=pathlib.Path, default=DEFAULT_SRDF)
  parser.add_argument("--out", type=pathlib.Path, default=constants.ROBOT_XML)
  parser.add_argument("--check", action="store_true",
                      help="compare with --out instead of writing it")
  args = parser.parse_args()
  xml, height = build_mjcf(args.urdf, args.srdf)
  if abs(height - constants.STAND_BASE_HEIGHT) > 1e-9:
    print(f"robots/oli/constants.py: set STAND_BASE_HEIGHT = {height} "
          f"(now {constants.STAND_BASE_HEIGHT})", file=sys.stderr)
    if args.check:
      return 1
  if args.check:
    same = args.out.is_file() and args.out.read_text() == xml
    print(f"{args.out}: {'up to date' if same else 'DIFFERS from the generator output'}")
    return 0 if same else 1
  args.out.write_text(xml)
  print(f"wrote {args.out} (stand pelvis height {height} m)")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
