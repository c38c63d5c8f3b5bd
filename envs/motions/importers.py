"""Motion files of other tools in and out: Unitree's retarget CSV, BeyondMimic's npz,
BVH motion capture (read into a `HumanMotion` for retargeting), and `import_clip`,
which picks the reader by format.

Every imported robot clip is rebuilt from its kinematic state (root pose and joints)
through our forward kinematics, so its bodies agree with the model the task simulates,
and is resampled to the rate the caller asks for (by default the robot's control rate).
Joint columns come in the order of the tool that wrote them; the tables below turn them
into our deploy order by name.
"""

from __future__ import annotations

import csv
import json
import os
import pathlib
from typing import Sequence

import mujoco
import numpy as np

import robots
from envs.motions.clip import (MotionClip, MotionError, check_arrays, clip_from_arrays,
                               load_clip, read_npz)
from envs.motions.kinematics import RobotKinematics, kinematics
from envs.motions.resample import resample

# --- joint orders -------------------------------------------------------------------

_SIDES = ("left", "right")


def _sided(*kinds: str) -> tuple[str, ...]:
  return tuple(f"{s}_{k}_joint" for s in _SIDES for k in kinds)


_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_WAIST = ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")

# Oli's URDF (HU_D04_01.urdf) lists the head after both arms; LimX's deploy order puts
# it (pitch first) between the waist and the arms.
_OLI_URDF_JOINTS = (
    _sided(*_LEG) + _WAIST
    + _sided("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_yaw",
             "wrist_pitch", "wrist_roll")
    + ("head_yaw_joint", "head_pitch_joint"))

# Isaac Lab orders an articulation's joints breadth-first over the kinematic tree: the
# order of `joint_pos` in BeyondMimic and unitree_rl_lab motion files of the G1, and of
# their policies' actions (unitree_rl_lab's deploy.yaml `joint_ids_map` maps it to the
# SDK order).
G1_ISAACLAB_JOINTS = tuple(f"{n}_joint" for n in (
    "left_hip_pitch", "right_hip_pitch", "waist_yaw",
    "left_hip_roll", "right_hip_roll", "waist_roll",
    "left_hip_yaw", "right_hip_yaw", "waist_pitch",
    "left_knee", "right_knee", "left_shoulder_pitch", "right_shoulder_pitch",
    "left_ankle_pitch", "right_ankle_pitch", "left_shoulder_roll", "right_shoulder_roll",
    "left_ankle_roll", "right_ankle_roll", "left_shoulder_yaw", "right_shoulder_yaw",
    "left_elbow", "right_elbow", "left_wrist_roll", "right_wrist_roll",
    "left_wrist_pitch", "right_wrist_pitch", "left_wrist_yaw", "right_wrist_yaw"))


def joint_orders(robot: str) -> dict[str, tuple[str, ...]]:
  """The joint orders a file of `robot` may use, by name: "deploy" (ours, the vendor
  SDK's), "urdf" (the vendor URDF's, Unitree's retarget CSVs), and for the G1
  "isaaclab" (BeyondMimic, unitree_rl_lab)."""
  deploy = robot_kinematics(robot).joint_names
  # The G1's URDF and MJCF list the joints in the SDK order.
  orders = {"deploy": deploy, "urdf": _OLI_URDF_JOINTS if robot == "oli" else deploy}
  if robot == "g1":
    orders["isaaclab"] = G1_ISAACLAB_JOINTS
  return orders


def joints_in_order(robot: str, order: str, where: str) -> tuple[str, ...]:
  """The joint names of `order` for `robot`; fails naming the allowed orders."""
  orders = joint_orders(robot)
  if order not in orders:
    raise MotionError(f"{where}: joint_order={order!r}; allowed for {robot!r}: "
                      f"{sorted(orders)}")
  return orders[order]


def robot_kinematics(robot: str) -> RobotKinematics:
  """`kinematics(robot)`, with a MotionError naming the known robots."""
  if robot not in robots.NAMES:
    raise MotionError(f"robot {robot!r} is not known; allowed: {list(robots.NAMES)}")
  return kinematics(robot)


def _columns(names: Sequence[str], wanted: Sequence[str], where: str) -> np.ndarray:
  """Indices that pick `wanted` out of columns named `names`."""
  missing = [n for n in wanted if n not in names]
  extra = [n for n in names if n not in wanted]
  if missing or extra or len(names) != len(wanted):
    raise MotionError(f"{where}: {len(names)} joint names do not match the robot's "
                      f"{len(wanted)} joints: missing {missing}, unknown {extra}; allowed: "
                      "each of the robot's joints once, in any order")
  return np.array([list(names).index(n) for n in wanted])


def robot_of(clip: MotionClip) -> str:
  """The robot a clip is for: its meta, or the robot whose deploy joints it names."""
  robot = clip.meta.get("robot")
  if robot is None:
    robot = next((r for r in robots.NAMES
                  if tuple(robots.get(r).SPEC.joint_names) == clip.joint_names), None)
  if robot not in robots.NAMES:
    raise MotionError(f"clip {clip.name!r}: meta 'robot' is {robot!r} and its "
                      f"joint_names match no robot; allowed robots: {list(robots.NAMES)}")
  return robot


def _check_fps(fps, where: str, key: str) -> float:
  try:
    value = float(fps)
  except (TypeError, ValueError):
    value = float("nan")
  if not np.isfinite(value) or value <= 0:
    raise MotionError(f"{where}: {key}={fps!r}; allowed: a positive number of frames "
                      "per second")
  return value


def _finish(clip: MotionClip, kin: RobotKinematics, out_fps: float | None,
            where: str) -> MotionClip:
  """`clip` at `out_fps` (default: the control rate), its arrays checked."""
  fps = 1.0 / kin.control_dt if out_fps is None else _check_fps(out_fps, where, "out_fps")
  if abs(fps - clip.fps) > 1e-9 * fps:
    clip = resample(clip, fps, kin)
  check_arrays(clip)
  return clip


def _existing(path: str | os.PathLike, kind: str) -> pathlib.Path:
  path = pathlib.Path(path)
  if not path.is_file():
    raise MotionError(f"{kind} {str(path)!r} does not exist")
  return path


# --- Unitree retarget CSV ---------------------------------------------------------------

ROOT_COLUMNS = 7                 # root x y z, quaternion x y z w
CSV_QUAT_TOL = 0.05              # |‖q‖ - 1| above this: the columns are not a quaternion


def read_csv_rows(path: pathlib.Path, width: int, layout: str) -> tuple[np.ndarray, list[int]]:
  """[T, width] numbers of a header-less CSV and the file row of each frame; fails
  naming the row of a bad line."""
  rows, numbers = [], []
  with path.open(newline="") as f:
    for number, row in enumerate(csv.reader(f), start=1):
      if not row or all(not cell.strip() for cell in row):
        continue
      if len(row) != width:
        raise MotionError(f"{str(path)!r} row {number}: {len(row)} columns; allowed: "
                          f"{width} ({layout})")
      try:
        values = [float(cell) for cell in row]
      except ValueError as e:
        raise MotionError(f"{str(path)!r} row {number}: {e}; allowed: numbers only, no "
                          "header row") from e
      if not np.all(np.isfinite(values)):
        raise MotionError(f"{str(path)!r} row {number} column "
                          f"{int(np.argmin(np.isfinite(values))) + 1}: non-finite value; "
                          "allowed: finite numbers")
      rows.append(values)
      numbers.append(number)
  if len(rows) < 2:
    raise MotionError(f"{str(path)!r}: {len(rows)} frames; allowed: at least 2")
  return np.asarray(rows, np.float64), numbers


def import_csv(path: str | os.PathLike, robot: str, fps: float,
               out_fps: float | None = None) -> MotionClip:
  """A Unitree retarget CSV (no header; per row root xyz, root quaternion x y z w, then
  the joints in URDF order) as a clip of `robot`. The file holds no frame rate: `fps`
  is the rate it was written at; the clip comes out at `out_fps` (default: the robot's
  control rate)."""
  path = _existing(path, "CSV motion file")
  fps = _check_fps(fps, str(path), "fps")
  kin = robot_kinematics(robot)
  urdf = joints_in_order(robot, "urdf", str(path))
  layout = (f"root x y z, root quaternion x y z w, then the {len(urdf)} joints of "
            f"{robot!r} in URDF order")
  table, rows = read_csv_rows(path, ROOT_COLUMNS + len(urdf), layout)
  quat_xyzw = table[:, 3:7]
  norm = np.linalg.norm(quat_xyzw, axis=1)
  bad = np.abs(norm - 1.0) > CSV_QUAT_TOL
  if bad.any():
    frame = int(np.argmax(bad))
    raise MotionError(f"{str(path)!r} row {rows[frame]}: root quaternion (columns 4-7) "
                      f"{quat_xyzw[frame]} has norm {norm[frame]:.4f}; allowed: unit "
                      f"quaternions (x, y, z, w) within {CSV_QUAT_TOL}")
  root_quat = (quat_xyzw / norm[:, None])[:, [3, 0, 1, 2]]
  joints = table[:, ROOT_COLUMNS:][:, _columns(urdf, kin.joint_names, str(path))]
  meta = {"name": path.stem, "source": path.name, "source_format": "unitree_csv",
          "source_fps": fps}
  clip = kin.make_clip(fps, table[:, :3], root_quat, joints, meta)
  return _finish(clip, kin, out_fps, str(path))


def export_csv(clip: MotionClip, path: str | os.PathLike) -> pathlib.Path:
  """Writes `clip` as a Unitree retarget CSV (the layout `import_csv` reads) at the
  clip's own rate, which the file does not record."""
  robot = robot_of(clip)
  path = pathlib.Path(path)
  if path.suffix != ".csv":
    raise MotionError(f"export_csv: {str(path)!r} must end in .csv")
  urdf = joints_in_order(robot, "urdf", f"clip {clip.name!r}")
  joints = clip.joint_pos[:, _columns(clip.joint_names, urdf, f"clip {clip.name!r}")]
  quat = clip.root_quat_w.astype(np.float64)
  table = np.concatenate([clip.root_pos_w, quat[:, [1, 2, 3, 0]], joints], axis=1)
  path.parent.mkdir(parents=True, exist_ok=True)
  np.savetxt(path, table, delimiter=",", fmt="%.9g")
  return path


# --- BeyondMimic npz --------------------------------------------------------------------


def body_order(robot: str, order: str) -> tuple[str, ...] | None:
  """The bodies of a file whose joints are in `order`: Isaac Lab numbers each link
  after the root by its joint, so the body order follows the joint order. None where
  the robot's bodies are not the root plus one per joint."""
  kin = robot_kinematics(robot)
  if order == "deploy":
    return kin.body_names
  m = kin.model
  owner = [kin.body_names[m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] - 1]
           for n in joints_in_order(robot, order, robot)]
  names = (kin.body_names[0], *owner)
  return names if sorted(names) == sorted(kin.body_names) else None


MAX_BODY_ERROR = 0.05   # m: mean body distance to our FK above this is a wrong joint order


def import_beyondmimic(path: str | os.PathLike, robot: str, joint_order: str | None = None,
                       out_fps: float | None = None,
                       max_body_error: float | None = MAX_BODY_ERROR) -> MotionClip:
  """A BeyondMimic motion npz as a clip of `robot`.

  Its joints are reordered by its `joint_names` when it has them; files without names
  (BeyondMimic's and unitree_rl_lab's own) need `joint_order` ("isaaclab" for theirs,
  "deploy" for ours, "urdf"). The root pose is body 0's; the other bodies are rebuilt
  by our FK. Where the file's bodies can be matched to ours (by name, or by an order
  that follows the joints), their mean distance to our FK must stay under
  `max_body_error` metres: a larger one means the joint order is wrong (None: no
  check). The clip comes out at `out_fps` (default: the robot's control rate).
  """
  path = _existing(path, "BeyondMimic motion file")
  where = str(path)
  kin = robot_kinematics(robot)
  arrays = read_npz(path)
  source = clip_from_arrays(arrays, name=path.stem)
  check_arrays(source)
  if source.joint_names:
    order_used = "joint_names"
    columns = _columns(source.joint_names, kin.joint_names, f"{where} key 'joint_names'")
  else:
    if joint_order is None:
      raise MotionError(f"{where}: no 'joint_names' key, so the order of its "
                        f"{source.joint_pos.shape[1]} joint columns is unknown; pass "
                        f"joint_order, one of {sorted(joint_orders(robot))} "
                        "(\"isaaclab\" for files written by BeyondMimic or unitree_rl_lab)")
    order_used = joint_order
    file_joints = joints_in_order(robot, joint_order, where)
    if source.joint_pos.shape[1] != len(file_joints):
      raise MotionError(f"{where}: key 'joint_pos' has {source.joint_pos.shape[1]} "
                        f"columns; allowed: the {len(file_joints)} joints of {robot!r}")
    columns = _columns(file_joints, kin.joint_names, where)
  if source.body_names and source.body_names[0] != kin.spec.root_body:
    raise MotionError(f"{where}: key 'body_names' starts with {source.body_names[0]!r}; "
                      f"allowed: body 0 is the root {kin.spec.root_body!r}")
  file_meta = {k: v for k, v in source.meta.items() if k != "name"}
  meta = {**file_meta, "name": path.stem, "source": path.name,
          "source_format": "beyondmimic", "source_fps": source.fps,
          "source_joint_order": order_used}
  clip = kin.make_clip(source.fps, source.root_pos_w.astype(np.float64),
                       source.root_quat_w.astype(np.float64),
                       source.joint_pos[:, columns].astype(np.float64), meta)
  error = _body_error(source, clip, robot, order_used)
  if error is not None:
    clip = clip.replace(meta={**clip.meta, "source_body_error_mm": 1e3 * error})
    if max_body_error is not None and error > max_body_error:
      raise MotionError(
          f"{where}: its bodies stand {1e3 * error:.0f} mm (mean) from our FK of its "
          f"joints read in {order_used!r} order; allowed: at most "
          f"{1e3 * max_body_error:.0f} mm. The joint order is likely wrong: try "
          f"joint_order among {sorted(joint_orders(robot))}")
  return _finish(clip, kin, out_fps, where)


def _body_error(source: MotionClip, clip: MotionClip, robot: str, order: str) -> float | None:
  """Mean distance (m) of the file's bodies to ours, where they can be matched."""
  ours = clip.body_names
  if source.body_names:
    names = source.body_names
  elif order in joint_orders(robot) and source.body_pos_w.shape[1] == len(ours):
    names = body_order(robot, order)
  else:
    return None
  if names is None:
    return None
  pairs = [(i, ours.index(n)) for i, n in enumerate(names) if n in ours]
  if not pairs:
    return None
  theirs, mine = (np.array(p) for p in zip(*pairs))
  return float(np.linalg.norm(source.body_pos_w[:, theirs] - clip.body_pos_w[:, mine],
                              axis=-1).mean())


def export_beyondmimic(clip: MotionClip, path: str | os.PathLike,
                       joint_order: str | None = None) -> pathlib.Path:
  """Writes `clip` in BeyondMimic's layout, joints (and bodies, which Isaac Lab numbers
  by their joints) in `joint_order` (default: Isaac Lab's where the robot has one, else
  the deploy order), with `joint_names` and `body_names` kept so name-aware readers need
  no order."""
  robot = robot_of(clip)
  if joint_order is None:
    joint_order = "isaaclab" if "isaaclab" in joint_orders(robot) else "deploy"
  path = pathlib.Path(path)
  if path.suffix != ".npz":
    raise MotionError(f"export_beyondmimic: {str(path)!r} must end in .npz")
  where = f"clip {clip.name!r}"
  joints = joints_in_order(robot, joint_order, where)
  jcols = _columns(clip.joint_names, joints, where)
  bodies = body_order(robot, joint_order) or clip.body_names
  bcols = np.array([clip.body_index(n) for n in bodies])
  f32 = lambda a: np.asarray(a, np.float32)
  path.parent.mkdir(parents=True, exist_ok=True)
  np.savez_compressed(
      path, fps=np.array([clip.fps], np.float32),
      joint_pos=f32(clip.joint_pos[:, jcols]), joint_vel=f32(clip.joint_vel[:, jcols]),
      body_pos_w=f32(clip.body_pos_w[:, bcols]), body_quat_w=f32(clip.body_quat_w[:, bcols]),
      body_lin_vel_w=f32(clip.body_lin_vel_w[:, bcols]),
      body_ang_vel_w=f32(clip.body_ang_vel_w[:, bcols]),
      joint_names=np.array(joints), body_names=np.array(bodies),
      meta=np.array(json.dumps(clip.meta, sort_keys=True)))
  return path


# --- dispatcher -----------------------------------------------------------------------

FORMATS = {".csv": "csv", ".npz": "npz", ".bvh": "bvh", ".json": "deepmimic"}


def import_clip(path: str | os.PathLike, robot: str, fmt: str | None = None,
                fps: float | None = None, joint_order: str | None = None,
                out_fps: float | None = None, human_options: dict | None = None) -> MotionClip:
  """A clip of `robot` from any motion file this package reads, by `fmt` or the suffix:
  "csv" (Unitree retarget CSV: needs `fps`), "npz" (ours, or BeyondMimic's: see
  `import_beyondmimic` for `joint_order`), "bvh" (motion capture, retargeted; options
  of `load_bvh` in `human_options`) and "deepmimic" (.json, retargeted)."""
  path = pathlib.Path(path)
  allowed = sorted(set(FORMATS.values()))
  fmt = fmt or FORMATS.get(path.suffix.lower())
  if fmt not in allowed:
    raise MotionError(f"{str(path)!r}: format {fmt or path.suffix!r} is not known; "
                      f"allowed: {allowed} (by suffix {sorted(FORMATS)} or fmt=)")
  if fmt == "csv":
    if fps is None:
      raise MotionError(f"{str(path)!r}: a CSV holds no frame rate; give it (--fps, or "
                        "fps=), the rate it was written at (the LAFAN1 retargets: 30)")
    _reject(path, fmt, joint_order=joint_order, human_options=human_options)
    return import_csv(path, robot, fps, out_fps)
  _reject(path, fmt, fps=fps)
  if fmt == "npz":
    _reject(path, fmt, human_options=human_options)
    return _import_npz(path, robot, joint_order, out_fps)
  _reject(path, fmt, joint_order=joint_order)
  from envs.motions.human import load_deepmimic
  from envs.motions.retarget import retarget
  if fmt == "bvh":
    from envs.motions.bvh import load_bvh
    human = load_bvh(path, **(human_options or {}))
  else:
    human = load_deepmimic(path)
  kin = robot_kinematics(robot)
  return _finish(retarget(human, kin, fps=out_fps), kin, out_fps, str(path))


def _reject(path: pathlib.Path, fmt: str, **given) -> None:
  for key, value in given.items():
    if value is not None:
      raise MotionError(f"{str(path)!r}: {key}={value!r} does not apply to format "
                        f"{fmt!r}")


def _import_npz(path: pathlib.Path, robot: str, joint_order: str | None,
                out_fps: float | None) -> MotionClip:
  """Our own clip files load as they are (checked for the robot); others go through
  `import_beyondmimic`."""
  kin = robot_kinematics(robot)
  arrays = read_npz(_existing(path, "motion file"))
  other = json.loads(str(arrays["meta"])).get("robot", robot) if "meta" in arrays else robot
  if other != robot:
    raise MotionError(f"{str(path)!r}: a clip of {other!r} (its meta); asked for {robot!r}")
  names = lambda key: tuple(str(n) for n in arrays.get(key, ()))
  if names("joint_names") == kin.joint_names and names("body_names") == kin.body_names:
    clip = load_clip(path)
    return _finish(clip.replace(meta={**clip.meta, "robot": robot}), kin, out_fps, str(path))
  return import_beyondmimic(path, robot, joint_order=joint_order, out_fps=out_fps)
