"""Motion clips on the CPU, without JAX: file round trips (Unitree CSV, BeyondMimic npz,
ours), resampling against analytic trajectories, every validation error, forward
kinematics against MuJoCo, the time operations, BVH reading and rendering."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from envs.motions import bvh, importers, render
from envs.motions.clip import (MotionError, check_arrays, clip_from_arrays, load_clip,
                               read_npz, save_clip)
from envs.motions.kinematics import kinematics, rotations
from envs.motions.library import library_files
from envs.motions.resample import concatenate, repeat, resample, reverse
from envs.motions.validate import validate

# An analytic motion: joints swing as sines about the stand pose, the root walks forward
# at SPEED and turns at YAW_RATE.
SPEED, YAW_RATE, AMPLITUDE, OMEGA = 0.3, 0.5, 0.15, 2.0


def analytic_state(kin, times: np.ndarray):
  """Root position, root quaternion (w-first), joints and their time derivatives."""
  j = len(kin.joint_names)
  phase = np.linspace(0.0, np.pi, j)
  joints = kin.default_qpos[kin.qpos_index] + AMPLITUDE * np.sin(OMEGA * times[:, None] + phase)
  joint_vel = AMPLITUDE * OMEGA * np.cos(OMEGA * times[:, None] + phase)
  height = kin.default_qpos[kin.root_qpos + 2]
  root_pos = np.c_[SPEED * times, np.zeros_like(times), np.full_like(times, height)]
  root_quat = Rotation.from_euler("z", YAW_RATE * times[:, None]).as_quat(scalar_first=True)
  return root_pos, root_quat, joints, joint_vel


def analytic_clip(robot="g1", fps=30.0, duration=2.0, name="analytic"):
  kin = kinematics(robot)
  times = np.arange(int(round(duration * fps)) + 1) / fps
  root_pos, root_quat, joints, _ = analytic_state(kin, times)
  return kin.make_clip(fps, root_pos, root_quat, joints, {"name": name})


def grounded_clip(robot="g1", frames=10, name="stand"):
  """The stand pose held still, its lowest sole on the floor: a clip validate accepts."""
  kin = kinematics(robot)
  q = np.tile(kin.default_qpos, (frames, 1))
  q[:, kin.root_qpos + 2] -= kin.sole_heights(kin.forward(q[:1]))[0].min()
  root_pos, root_quat, joints = kin.split_qpos(q)
  return kin.make_clip(50.0, root_pos, root_quat, joints, {"name": name})


def write_csv(path, clip, robot):
  urdf = importers.joint_orders(robot)["urdf"]
  cols = [clip.joint_names.index(n) for n in urdf]
  quat = clip.root_quat_w[:, [1, 2, 3, 0]]
  np.savetxt(path, np.c_[clip.root_pos_w, quat, clip.joint_pos[:, cols]], delimiter=",")
  return path


def same_rotations(a, b, atol):
  angle = (rotations(a).inv() * rotations(b)).magnitude()
  return float(angle.max()) < atol


# --- joint orders ---------------------------------------------------------------------


def test_oli_urdf_order_matches_vendor_urdf(shared_dir):
  urdf = shared_dir / "robots" / "limx_oli_HU_D04_01" / "HU_D04_01.urdf"
  if not urdf.is_file():
    pytest.skip(f"{urdf} is absent")
  moving = tuple(j.get("name") for j in ET.parse(urdf).getroot().findall("joint")
                 if j.get("type") not in ("fixed", "floating"))
  assert importers.joint_orders("oli")["urdf"] == moving
  assert sorted(moving) == sorted(kinematics("oli").joint_names)
  assert moving != kinematics("oli").joint_names   # the head moves: reordering matters


def test_g1_urdf_order_matches_vendor_model(shared_dir):
  mjcf = shared_dir / "robots" / "unitree_g1_29dof" / "g1_29dof.xml"
  if not mjcf.is_file():
    pytest.skip(f"{mjcf} is absent")
  model = mujoco.MjModel.from_xml_path(str(mjcf))
  hinges = tuple(model.joint(j).name for j in range(model.njnt)
                 if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE)
  assert importers.joint_orders("g1")["urdf"] == hinges == kinematics("g1").joint_names


def test_g1_isaaclab_order_is_breadth_first():
  m = kinematics("g1").model
  order, queue = [], [1]
  while queue:
    body = queue.pop(0)
    children = [b for b in range(m.nbody) if m.body_parentid[b] == body and b != body]
    for child in children:
      order += [m.joint(j).name for j in range(m.njnt) if m.jnt_bodyid[j] == child]
    queue += children
  assert tuple(order) == importers.G1_ISAACLAB_JOINTS


# --- Unitree CSV ------------------------------------------------------------------------


@pytest.mark.parametrize("robot", ["g1", "oli"])
def test_csv_npz_csv_round_trip(tmp_path, robot):
  source = analytic_clip(robot, fps=50.0)
  csv_in = write_csv(tmp_path / "walk.csv", source, robot)
  clip = importers.import_csv(csv_in, robot, fps=50.0, out_fps=50.0)
  assert clip.meta["robot"] == robot and clip.meta["source_fps"] == 50.0
  np.testing.assert_allclose(clip.joint_pos, source.joint_pos, atol=1e-6)
  loaded = load_clip(save_clip(clip, tmp_path / "walk.npz"))
  csv_out = importers.export_csv(loaded, tmp_path / "again.csv")
  before, after = np.loadtxt(csv_in, delimiter=","), np.loadtxt(csv_out, delimiter=",")
  assert before.shape == after.shape
  np.testing.assert_allclose(after[:, :3], before[:, :3], atol=1e-6)
  np.testing.assert_allclose(after[:, 7:], before[:, 7:], atol=1e-6)
  assert same_rotations(after[:, [6, 3, 4, 5]], before[:, [6, 3, 4, 5]], atol=1e-5)


def test_csv_columns_land_on_named_joints(tmp_path):
  """Oli's CSV lists the head last (URDF order); the clip holds it where deploy does."""
  kin = kinematics("oli")
  urdf = importers.joint_orders("oli")["urdf"]
  row = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, np.zeros(len(urdf))]
  row[7 + urdf.index("head_yaw_joint")] = 0.3
  path = tmp_path / "head.csv"
  np.savetxt(path, np.stack([row, row]), delimiter=",")
  clip = importers.import_csv(path, "oli", fps=30.0, out_fps=30.0)
  assert clip.joint_pos[0, kin.joint_names.index("head_yaw_joint")] == pytest.approx(0.3)
  assert np.count_nonzero(clip.joint_pos[0]) == 1


def test_csv_errors_name_file_row_and_allowed(tmp_path):
  path = write_csv(tmp_path / "bad.csv", analytic_clip(), "g1")
  lines = path.read_text().splitlines()
  lines[3] = ",".join(lines[3].split(",")[:-1])
  path.write_text("\n".join(lines))
  with pytest.raises(MotionError, match=r"bad\.csv'? row 4: 35 columns; allowed: 36"):
    importers.import_csv(path, "g1", fps=30.0)
  path.write_text("x,y,z\n" + "\n".join(lines[:3]))
  with pytest.raises(MotionError, match=r"row 1: 3 columns"):
    importers.import_csv(path, "g1", fps=30.0)
  path.write_text("\n".join(lines[:3]))
  with pytest.raises(MotionError, match=r"fps=0.*positive"):
    importers.import_csv(path, "g1", fps=0)
  lines = lines[:3]
  lines[1] = ",".join(["0"] * 36)
  path.write_text("\n".join(lines))
  with pytest.raises(MotionError, match=r"bad\.csv.? row 2: root quaternion .* norm 0\.0000"):
    importers.import_csv(path, "g1", fps=30.0)
  with pytest.raises(MotionError, match=r"robot 'h1' is not known"):
    importers.import_csv(path, "h1", fps=30.0)


# --- BeyondMimic npz --------------------------------------------------------------------


def test_export_import_beyondmimic_round_trip(tmp_path):
  clip = analytic_clip(fps=50.0)
  clip = clip.replace(meta={**clip.meta, "robot": "g1"})
  path = importers.export_beyondmimic(clip, tmp_path / "walk_bm.npz")
  arrays = read_npz(path)
  names = tuple(str(n) for n in arrays["joint_names"])
  assert names == importers.G1_ISAACLAB_JOINTS
  np.testing.assert_allclose(arrays["joint_pos"][:, 3],
                             clip.joint_pos[:, clip.joint_names.index(names[3])])
  bodies = [str(b) for b in arrays["body_names"]]
  assert bodies[0] == "pelvis" and bodies[3] == "waist_yaw_link"
  np.testing.assert_allclose(arrays["body_pos_w"][:, 3],
                             clip.body_pos_w[:, clip.body_index("waist_yaw_link")])
  back = importers.import_beyondmimic(path, "g1", out_fps=50.0)
  np.testing.assert_allclose(back.joint_pos, clip.joint_pos, atol=1e-6)
  np.testing.assert_allclose(back.body_pos_w, clip.body_pos_w, atol=1e-5)
  assert back.meta["source_body_error_mm"] < 0.1


def test_oli_exports_to_beyondmimic_in_its_deploy_order(tmp_path):
  """Oli has no Isaac Lab order: its BeyondMimic file keeps the deploy order."""
  clip = load_clip(library_files("oli")[0])
  arrays = read_npz(importers.export_beyondmimic(clip, tmp_path / "oli_bm.npz"))
  assert tuple(str(n) for n in arrays["joint_names"]) == clip.joint_names
  back = importers.import_beyondmimic(tmp_path / "oli_bm.npz", "oli", out_fps=clip.fps)
  np.testing.assert_allclose(back.joint_pos, clip.joint_pos, atol=1e-6)


def test_beyondmimic_layout_without_names_needs_joint_order(tmp_path):
  """Their files carry no names: joints and bodies in Isaac Lab's order, fps as [50]."""
  clip = analytic_clip(fps=50.0).replace(meta={"robot": "g1", "name": "walk"})
  full = read_npz(importers.export_beyondmimic(clip, tmp_path / "full.npz"))
  path = tmp_path / "theirs.npz"
  np.savez(path, fps=[50], **{k: full[k] for k in (
      "joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w",
      "body_ang_vel_w")})
  with pytest.raises(MotionError, match=r"theirs\.npz.*no 'joint_names'.*joint_order"):
    importers.import_beyondmimic(path, "g1")
  back = importers.import_beyondmimic(path, "g1", joint_order="isaaclab")
  assert back.fps == 50.0 and back.meta["source_joint_order"] == "isaaclab"
  np.testing.assert_allclose(back.joint_pos, clip.joint_pos, atol=1e-6)
  np.testing.assert_allclose(back.root_pos_w, clip.root_pos_w, atol=1e-6)
  with pytest.raises(MotionError, match=r"mm \(mean\) from our FK.*'deploy' order"):
    importers.import_beyondmimic(path, "g1", joint_order="deploy")
  with pytest.raises(MotionError, match=r"joint_order='isaaclab'; allowed for 'oli'"):
    importers.import_beyondmimic(path, "oli", joint_order="isaaclab")


# --- dispatcher -------------------------------------------------------------------------


def test_import_clip_dispatches_and_rejects(tmp_path):
  clip = analytic_clip(fps=50.0)
  csv_path = write_csv(tmp_path / "walk.csv", clip, "g1")
  from_csv = importers.import_clip(csv_path, "g1", fps=50.0)
  assert from_csv.fps == 50.0
  ours = save_clip(from_csv, tmp_path / "walk.npz")
  np.testing.assert_allclose(importers.import_clip(ours, "g1").joint_pos, from_csv.joint_pos)
  bm = importers.export_beyondmimic(from_csv, tmp_path / "walk_bm.npz")
  np.testing.assert_allclose(importers.import_clip(bm, "g1").joint_pos, from_csv.joint_pos,
                             atol=1e-6)
  with pytest.raises(MotionError, match=r"walk\.csv'?: a CSV holds no frame rate"):
    importers.import_clip(csv_path, "g1")
  with pytest.raises(MotionError, match=r"fps=30 does not apply to format 'npz'"):
    importers.import_clip(ours, "g1", fps=30)
  with pytest.raises(MotionError, match=r"format '\.txt' is not known; allowed"):
    importers.import_clip(tmp_path / "walk.txt", "g1")
  with pytest.raises(MotionError, match=r"a clip of 'g1' \(its meta\); asked for 'oli'"):
    importers.import_clip(ours, "oli")


# --- resampling -------------------------------------------------------------------------


def test_resample_matches_analytic_trajectory():
  kin = kinematics("g1")
  source = analytic_clip(fps=30.0, duration=3.0)
  clip = resample(source, 50.0, kin)
  assert clip.fps == 50.0 and clip.num_frames == 151
  times = np.arange(clip.num_frames) / clip.fps
  root_pos, root_quat, joints, joint_vel = analytic_state(kin, times)
  h = 1.0 / 30.0
  # linear interpolation of a sine: at most amplitude * omega^2 * h^2 / 8
  bound = AMPLITUDE * OMEGA**2 * h**2 / 8
  assert np.abs(clip.joint_pos - joints).max() < 1.1 * bound + 1e-6
  np.testing.assert_allclose(clip.root_pos_w, root_pos, atol=1e-5)
  assert same_rotations(clip.root_quat_w, root_quat, atol=1e-5)   # slerp at a constant rate
  inner = slice(1, -1)
  assert np.abs(clip.joint_vel[inner] - joint_vel[inner]).max() < 0.02 * AMPLITUDE * OMEGA
  np.testing.assert_allclose(clip.body_lin_vel_w[inner, 0], [[SPEED, 0.0, 0.0]] * 149,
                             atol=1e-3)
  np.testing.assert_allclose(clip.body_ang_vel_w[inner, 0], [[0.0, 0.0, YAW_RATE]] * 149,
                             atol=1e-3)


def test_resample_rejects_bad_rate():
  with pytest.raises(MotionError, match="fps=0"):
    resample(analytic_clip(), 0, kinematics("g1"))


# --- validation errors ------------------------------------------------------------------


def _arrays(clip):
  return {"fps": np.array([clip.fps]), "joint_pos": clip.joint_pos,
          "joint_vel": clip.joint_vel, "body_pos_w": clip.body_pos_w,
          "body_quat_w": clip.body_quat_w, "body_lin_vel_w": clip.body_lin_vel_w,
          "body_ang_vel_w": clip.body_ang_vel_w,
          "joint_names": np.array(clip.joint_names), "body_names": np.array(clip.body_names)}


def test_valid_clip_passes():
  clip = grounded_clip()
  assert validate(clip, kinematics("g1")) is clip


def test_missing_and_bad_fps():
  arrays = _arrays(grounded_clip())
  del arrays["fps"]
  with pytest.raises(MotionError, match=r"clip 'c': missing keys \['fps'\]"):
    clip_from_arrays(arrays, "c")
  arrays["fps"] = np.array([-5.0])
  with pytest.raises(MotionError, match=r"clip 'c': field 'fps' .*positive"):
    clip_from_arrays(arrays, "c")


def test_wrong_joint_count_and_names():
  kin = kinematics("g1")
  clip = grounded_clip(name="short")
  with pytest.raises(MotionError, match=r"clip 'short': field 'joint_names' has 28 names "
                     "for 29 columns"):
    check_arrays(clip.replace(joint_names=clip.joint_names[:-1]))
  swapped = clip.joint_names[1::-1] + clip.joint_names[2:]
  with pytest.raises(MotionError, match=r"clip 'short': field 'joint_names' .* deploy order"):
    validate(clip.replace(joint_names=swapped), kin)
  with pytest.raises(MotionError, match=r"clip 'short': field 'joint_vel' has shape"):
    check_arrays(clip.replace(joint_vel=clip.joint_vel[:, :-1]))
  with pytest.raises(MotionError, match=r"clip 'short': meta robot is 'oli'"):
    validate(clip.replace(meta={**clip.meta, "robot": "oli"}), kin)


def test_non_finite_value_names_field_and_frame():
  clip = grounded_clip(name="nan")
  joints = clip.joint_pos.copy()
  joints[5, 3] = np.nan
  with pytest.raises(MotionError, match=r"clip 'nan': field 'joint_pos' frame 5: non-finite"):
    validate(clip.replace(joint_pos=joints), kinematics("g1"))


def test_non_unit_quaternion_names_field_frame_body(tmp_path):
  clip = grounded_clip(name="quat")
  quat = clip.body_quat_w.copy()
  quat[7, 2] *= 1.5
  with pytest.raises(MotionError, match=r"clip 'quat': field 'body_quat_w' frame 7 body 2: "
                     r"norm 1\.5000"):
    load_clip(save_clip(clip.replace(body_quat_w=quat), tmp_path / "quat.npz"))


def test_joint_limit_violation_and_clamp():
  kin = kinematics("g1")
  clip = grounded_clip(name="limits")
  j = kin.joint_names.index("left_knee_joint")
  joints = clip.joint_pos.copy()
  joints[4, j] = kin.joint_range[j, 1] + 0.2
  bad = clip.replace(joint_pos=joints)
  with pytest.raises(MotionError, match=r"clip 'limits': field 'joint_pos' frame 4 joint "
                     r"'left_knee_joint': .* outside its range"):
    validate(bad, kin)
  clamped = validate(bad, kin, clip_to_limits=True)
  assert clamped.joint_pos[4, j] == pytest.approx(kin.joint_range[j, 1], abs=1e-6)
  assert clamped.meta["clamped_to_limits"] == 1
  poses = kin.forward(kin.clip_qpos(clamped))
  np.testing.assert_allclose(clamped.body_pos_w, poses.body_pos, atol=1e-6)


def test_feet_below_floor_names_frame():
  kin = kinematics("g1")
  clip = grounded_clip(name="sunk")
  root = clip.root_pos_w.copy()
  root[6, 2] -= 0.05
  sunk = kin.make_clip(clip.fps, root, clip.root_quat_w, clip.joint_pos, clip.meta)
  with pytest.raises(MotionError, match=r"clip 'sunk': field 'body_pos_w' frame 6: a sole "
                     r"is 5\d\.\d mm below the floor"):
    validate(sunk, kin)


# --- forward kinematics -----------------------------------------------------------------


@pytest.mark.parametrize("robot", ["g1", "oli"])
def test_body_poses_match_mujoco(robot):
  kin = kinematics(robot)
  rng = np.random.default_rng(0)
  lo, hi = kin.joint_range.T
  joints = rng.uniform(lo, hi, size=(2, len(lo)))
  root_pos = rng.normal(size=(2, 3))
  root_quat = Rotation.random(2, random_state=1).as_quat(scalar_first=True)
  clip = kin.make_clip(30.0, root_pos, root_quat, joints, {"name": "random"})
  m = kin.model
  d = mujoco.MjData(m)
  for t in range(2):
    d.qpos[:] = m.qpos0
    for name, value in zip(kin.joint_names, joints[t]):
      d.qpos[m.jnt_qposadr[m.joint(name).id]] = value
    free = m.jnt_qposadr[m.joint(0).id]
    d.qpos[free:free + 7] = np.r_[root_pos[t], root_quat[t]]
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(clip.body_pos_w[t], d.xpos[1:], atol=1e-5)
    assert same_rotations(clip.body_quat_w[t], d.xquat[1:], atol=1e-5)
  assert clip.body_names == tuple(m.body(b).name for b in range(1, m.nbody))


# --- time operations --------------------------------------------------------------------


def straight_clip(duration=1.0, fps=50.0):
  """Forward walk without turning: joints sine, root at SPEED along x."""
  kin = kinematics("g1")
  times = np.arange(int(round(duration * fps)) + 1) / fps
  root_pos, _, joints, _ = analytic_state(kin, times)
  return kin.make_clip(fps, root_pos, np.tile([1.0, 0, 0, 0], (len(times), 1)), joints,
                       {"name": "straight"})


def test_repeat_accumulates_travel_and_is_continuous():
  kin = kinematics("g1")
  clip = straight_clip()
  looped = repeat(clip, 3, kin)
  assert looped.num_frames == 3 * (clip.num_frames - 1) + 1
  assert looped.duration == pytest.approx(3 * clip.duration)
  travel = clip.root_pos_w[-1, 0] - clip.root_pos_w[0, 0]
  assert looped.root_pos_w[-1, 0] - looped.root_pos_w[0, 0] == pytest.approx(3 * travel, abs=1e-4)
  steps = np.linalg.norm(np.diff(looped.root_pos_w, axis=0), axis=1)
  assert steps.max() < 1.01 * SPEED / clip.fps   # no jump at the seams
  with pytest.raises(MotionError, match="count=0"):
    repeat(clip, 0, kin)


def test_reverse_plays_backwards():
  kin = kinematics("g1")
  clip = straight_clip()
  back = reverse(clip, kin)
  assert back.duration == pytest.approx(clip.duration)
  np.testing.assert_allclose(back.joint_pos, clip.joint_pos[::-1])
  np.testing.assert_allclose(back.root_pos_w, clip.root_pos_w[::-1])
  np.testing.assert_allclose(back.joint_vel[1:-1], -clip.joint_vel[::-1][1:-1], atol=1e-4)


def test_concatenate_joins_where_the_last_ended():
  kin = kinematics("g1")
  a, b = analytic_clip(fps=50.0, duration=1.0), straight_clip()
  both = concatenate([a, b], kin, transition_s=0.2)
  n = 10
  assert both.num_frames == a.num_frames + n + b.num_frames
  start = a.num_frames + n
  np.testing.assert_allclose(both.root_pos_w[start, :2], a.root_pos_w[-1, :2], atol=1e-5)
  # b starts facing where a ended (a turned by YAW_RATE * 1 s)
  x_axis = rotations(both.root_quat_w[start:start + 1]).apply([1.0, 0, 0])[0]
  assert np.arctan2(x_axis[1], x_axis[0]) == pytest.approx(YAW_RATE * a.duration, abs=1e-4)
  steps = np.linalg.norm(np.diff(both.root_pos_w, axis=0), axis=1)
  assert steps.max() < 1.05 * SPEED / a.fps
  assert both.duration == pytest.approx(a.duration + b.duration + (n + 1) / a.fps)
  with pytest.raises(MotionError, match="runs at 30.0 fps"):
    concatenate([a, analytic_clip(fps=30.0, name="slow")], kin)


# --- BVH --------------------------------------------------------------------------------


def _bvh_joint(name, offset, children, indent=0, root=False):
  pad = "  " * indent
  channels = ("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
              if root else "CHANNELS 3 Zrotation Xrotation Yrotation")
  text = (f"{pad}{'ROOT' if root else 'JOINT'} {name}\n{pad}{{\n"
          f"{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}\n{pad}  {channels}\n")
  for child in children:
    text += _bvh_joint(*child, indent=indent + 1)
  if not children:
    text += f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 -5 0\n{pad}  }}\n"
  return text + f"{pad}}}\n"


def _t_pose_skeleton(prefix=""):
  """A CMU-like T-pose in cm, y up, facing +z (its left on +x)."""
  def leg(side, x):
    return (f"{prefix}{side}UpLeg", (x, -5, 0), [(f"{prefix}{side}Leg", (0, -42, 0), [
        (f"{prefix}{side}Foot", (0, -41, 0), [])])])

  def arm(side, x):
    s = np.sign(x)
    return (f"{prefix}{side}Arm", (x, 20, 0), [(f"{prefix}{side}ForeArm", (27 * s, 0, 0), [
        (f"{prefix}{side}Hand", (26 * s, 0, 0), [])])])
  return (f"{prefix}Hips", (0, 0, 0), [
      leg("Left", 9), leg("Right", -9),
      (f"{prefix}Spine", (0, 10, 0), [(f"{prefix}Spine1", (0, 14, 0), [
          (f"{prefix}Neck", (0, 20, 0), [(f"{prefix}Head", (0, 8, 0), [])]),
          arm("Left", 17), arm("Right", -17)])])])


def write_bvh(path, frames, skeleton=None):
  skeleton = skeleton or _t_pose_skeleton()
  body = _bvh_joint(*skeleton, root=True)
  rows = "\n".join(" ".join(f"{v:.6f}" for v in f) for f in frames)
  path.write_text(f"HIERARCHY\n{body}MOTION\nFrames: {len(frames)}\nFrame Time: 0.04\n{rows}\n")
  return path


def _bvh_frames():
  width = 6 + 3 * 16
  zero = np.zeros(width)
  zero[1] = 95.0                       # hips 95 cm up
  turned = zero.copy()
  turned[3:6] = [10.0, 20.0, 30.0]     # hips Z, X, Y rotation (deg)
  return [zero, turned, zero]


def test_bvh_reads_keypoints_in_metres_z_up_facing_x(tmp_path):
  human = bvh.load_bvh(write_bvh(tmp_path / "t_pose.bvh", _bvh_frames()))
  assert human.num_frames == 3 and human.times[-1] == pytest.approx(0.08)
  p = {k: v[0] for k, v in human.positions.items()}
  np.testing.assert_allclose(p["pelvis"], [0.0, 0.0, 0.95], atol=1e-9)
  np.testing.assert_allclose(p["left_hip"], [0.0, 0.09, 0.90], atol=1e-9)
  np.testing.assert_allclose(p["right_foot"], [0.0, -0.09, 0.07], atol=1e-9)
  np.testing.assert_allclose(p["left_hand"], [0.0, 0.70, 1.39], atol=1e-9)
  for key, quat in human.orientations.items():   # the zero pose is aligned with the world
    np.testing.assert_allclose(quat[0], [1.0, 0.0, 0.0, 0.0], atol=1e-9, err_msg=key)
  # BVH Euler channels are intrinsic in their order; y up, +z forward -> z up, +x forward
  to_world = Rotation.from_matrix([[0, 0, 1], [1, 0, 0], [0, 1, 0]])
  hips = to_world * Rotation.from_euler("ZXY", [10, 20, 30], degrees=True) * to_world.inv()
  assert same_rotations(human.orientations["pelvis"][1:2], hips.as_quat(scalar_first=True)[None],
                        atol=1e-6)
  assert same_rotations(human.orientations["left_foot"][1:2],
                        hips.as_quat(scalar_first=True)[None], atol=1e-6)


def test_bvh_rest_frame_mapping_and_errors(tmp_path):
  frames = _bvh_frames()
  path = write_bvh(tmp_path / "named.bvh", frames, _t_pose_skeleton("mixamorig:"))
  rested = bvh.load_bvh(path, rest_frame=1)
  np.testing.assert_allclose(rested.orientations["pelvis"][1], [1.0, 0, 0, 0], atol=1e-9)
  mapped = bvh.load_bvh(path, mapping={"torso": "mixamorig:Spine"})
  assert mapped.positions["torso"][0, 2] == pytest.approx(1.05)
  with pytest.raises(MotionError, match=r"mapping 'torso' -> 'Chest': no such joint"):
    bvh.load_bvh(path, mapping={"torso": "Chest"})
  with pytest.raises(MotionError, match=r"mapping keys \['tail'\] are not keypoints"):
    bvh.load_bvh(path, mapping={"tail": "Hips"})
  with pytest.raises(MotionError, match=r"scale=1.*leg \(hip to foot\) is 83\.000 m"):
    bvh.load_bvh(path, scale=1.0)
  with pytest.raises(MotionError, match=r"rest_frame=3; allowed"):
    bvh.load_bvh(path, rest_frame=3)
  skeleton = _t_pose_skeleton()
  upper = skeleton[2][2][2][0][2]                                # Spine1's children
  skeleton[2][2] = ("LowerBack", (0, 10, 0), [("UpperBack", (0, 14, 0), upper)])
  renamed = write_bvh(tmp_path / "renamed.bvh", frames, skeleton)
  with pytest.raises(MotionError, match=r"renamed\.bvh'?: no joint for keypoints \['torso'\]"):
    bvh.load_bvh(renamed)
  (tmp_path / "broken.bvh").write_text("HIERARCHY\nJOINT x\n")
  with pytest.raises(MotionError, match=r"broken\.bvh'? is not a readable BVH file"):
    bvh.load_bvh(tmp_path / "broken.bvh")


def test_bvh_retargets_through_import_clip(tmp_path):
  path = write_bvh(tmp_path / "t_pose.bvh", _bvh_frames())
  clip = importers.import_clip(path, "g1")
  assert clip.fps == 50.0 and clip.meta["source"] == "t_pose.bvh"
  assert clip.meta["keypoint_error_mm"] < 20.0
  validate(clip, kinematics("g1"))
  with pytest.raises(MotionError, match=r"joint_order='isaaclab' does not apply to format 'bvh'"):
    importers.import_clip(path, "g1", joint_order="isaaclab")


# --- rendering --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gl():
  try:
    return render.gl_backend()
  except MotionError as e:
    pytest.skip(str(e))


def test_render_strip_and_video_write_files(tmp_path, gl):
  clip = straight_clip(duration=0.2).replace(meta={"name": "straight", "robot": "g1"})
  png = render.render_strip(clip, tmp_path / "strip.png", frames=[0, 10], width=48,
                            height=64, reference=clip)
  assert png.stat().st_size > 0
  mp4 = render.render_video(clip, tmp_path / "walk.mp4", width=48, height=64, fps=10.0)
  assert mp4.stat().st_size > 0
  with pytest.raises(MotionError, match=r"size 47x64; allowed: even"):
    render.render_video(clip, tmp_path / "odd.mp4", width=47, height=64)
  with pytest.raises(MotionError, match=r"frames \[99\]; allowed"):
    render.render_strip(clip, tmp_path / "s.png", frames=[99])
  kin = kinematics("g1")
  image = render.render_pose(kin.model, kin.default_qpos, "pelvis", width=32, height=24)
  assert image.shape == (24, 32, 3) and image.std() > 0


def test_strip_frames_choices():
  clip = straight_clip()
  assert render.strip_frames(clip, every_s=0.5) == [0, 25, 50]
  assert render.strip_frames(clip, count=3) == [0, 25, 50]
  with pytest.raises(MotionError, match="frames or every_s, not both"):
    render.strip_frames(clip, frames=[0], every_s=1.0)


def test_meta_survives_npz(tmp_path):
  clip = grounded_clip().replace(meta={"name": "stand", "robot": "g1", "loop": True})
  loaded = load_clip(save_clip(clip, tmp_path / "stand.npz"))
  assert loaded.meta == json.loads(json.dumps(clip.meta))
