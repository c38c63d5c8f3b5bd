"""Unitree G1 (29 DoF) constants: joint order, PD gains, stand pose, sensor names.

Kinematics, masses and effort limits come from Unitree's MJCF (g1_29dof.xml); the
controller numbers come from one public training setup, Unitree's own IsaacLab task
"Unitree-G1-29dof-Velocity" (the G1 task of the PvP paper):
  github.com/unitreerobotics/unitree_rl_lab
    source/unitree_rl_lab/unitree_rl_lab/assets/robots/unitree.py  UNITREE_G1_29DOF_CFG
      (actuator stiffness/damping, init_state.joint_pos, armature 0.01)
    source/unitree_rl_lab/unitree_rl_lab/tasks/locomotion/robots/g1/29dof/velocity_env_cfg.py
      (JointPositionActionCfg scale=0.25, use_default_offset=True; sim dt 0.005,
       decimation 4, i.e. a 50 Hz policy)
That source covers all 29 joints, so no joint needed a value of our own. Two choices
differ from it on purpose and are documented here:
  - torque limits are Unitree's MJCF actuatorfrcrange (hip roll 88, ankles and waist
    roll/pitch 50 N m); unitree_rl_lab's IsaacLab actuators use 139 / 25 / 25 N m;
  - one published revision of UNITREE_G1_29DOF_CFG damps the arms and wrists with
    kd 10; we use kd 1, the value of the other revisions and of most public copies.
scripts/build_g1_mjcf.py writes robots/g1/g1.xml from these numbers.
"""

from __future__ import annotations

import pathlib

import numpy as np

from robots.common import RobotSpec

MODEL_DIR = pathlib.Path(__file__).resolve().parent
ROBOT_XML = MODEL_DIR / "g1.xml"
SCENE_XML = MODEL_DIR / "scene.xml"

# Unitree's deploy (SDK) order; it is also the MJCF tree order and the actuator order.
_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_WAIST = ("waist_yaw", "waist_roll", "waist_pitch")
_ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll",
        "wrist_pitch", "wrist_yaw")
JOINT_KINDS: tuple[str, ...] = (
    tuple(f"left_{k}" for k in _LEG) + tuple(f"right_{k}" for k in _LEG) + _WAIST
    + tuple(f"left_{k}" for k in _ARM) + tuple(f"right_{k}" for k in _ARM))
JOINT_NAMES: tuple[str, ...] = tuple(f"{k}_joint" for k in JOINT_KINDS)


def side_free_kind(joint_name: str) -> str:
  """'left_knee_joint' -> 'knee': the key of the per-kind tables below."""
  kind = joint_name.removesuffix("_joint")
  for side in ("left_", "right_"):
    kind = kind.removeprefix(side)
  return kind


# kind: (kp N m/rad, kd N m s/rad) -- unitree_rl_lab UNITREE_G1_29DOF_CFG.
PD_GAINS: dict[str, tuple[float, float]] = {
    "hip_pitch": (100.0, 2.0), "hip_roll": (100.0, 2.0), "hip_yaw": (100.0, 2.0),
    "knee": (150.0, 4.0),
    "ankle_pitch": (40.0, 2.0), "ankle_roll": (40.0, 2.0),
    "waist_yaw": (200.0, 5.0), "waist_roll": (40.0, 5.0), "waist_pitch": (40.0, 5.0),
    "shoulder_pitch": (40.0, 1.0), "shoulder_roll": (40.0, 1.0),
    "shoulder_yaw": (40.0, 1.0), "elbow": (40.0, 1.0),
    "wrist_roll": (40.0, 1.0), "wrist_pitch": (40.0, 1.0), "wrist_yaw": (40.0, 1.0),
}

# kind: symmetric effort limit, N m -- Unitree's MJCF actuatorfrcrange.
TORQUE_LIMITS: dict[str, float] = {
    "hip_pitch": 88.0, "hip_roll": 88.0, "hip_yaw": 88.0, "knee": 139.0,
    "ankle_pitch": 50.0, "ankle_roll": 50.0,
    "waist_yaw": 88.0, "waist_roll": 50.0, "waist_pitch": 50.0,
    "shoulder_pitch": 25.0, "shoulder_roll": 25.0, "shoulder_yaw": 25.0, "elbow": 25.0,
    "wrist_roll": 25.0, "wrist_pitch": 5.0, "wrist_yaw": 5.0,
}

# Stand pose, rad -- unitree_rl_lab UNITREE_G1_29DOF_CFG.init_state.joint_pos (also the
# offset of its position actions); joints it does not name are 0.
_STAND_POSE: dict[str, float] = {
    "left_hip_pitch": -0.1, "right_hip_pitch": -0.1,
    "left_knee": 0.3, "right_knee": 0.3,
    "left_ankle_pitch": -0.2, "right_ankle_pitch": -0.2,
    "left_shoulder_pitch": 0.3, "right_shoulder_pitch": 0.3,
    "left_shoulder_roll": 0.25, "right_shoulder_roll": -0.25,
    "left_elbow": 0.97, "right_elbow": 0.97,
    "left_wrist_roll": 0.15, "right_wrist_roll": -0.15,
}

# kind: joint velocity limit, rad/s -- unitree_rl_lab velocity_limit_sim of the motor
# driving it (N7520-14.3: 32, N7520-22.5: 20, N5020-16: 37, W4010-25: 22). MuJoCo does
# not enforce it; environments penalise approaching it.
VELOCITY_LIMITS: dict[str, float] = {
    "hip_pitch": 32.0, "hip_roll": 20.0, "hip_yaw": 32.0, "knee": 20.0,
    "ankle_pitch": 37.0, "ankle_roll": 37.0,
    "waist_yaw": 32.0, "waist_roll": 37.0, "waist_pitch": 37.0,
    "shoulder_pitch": 37.0, "shoulder_roll": 37.0, "shoulder_yaw": 37.0, "elbow": 37.0,
    "wrist_roll": 37.0, "wrist_pitch": 22.0, "wrist_yaw": 22.0,
}

# Joint ranges, rad -- Unitree's MJCF; scripts/build_g1_mjcf.py checks them against it.
_RANGES: dict[str, tuple[float, float]] = {
    "hip_pitch": (-2.5307, 2.8798),
    "left_hip_roll": (-0.5236, 2.9671), "right_hip_roll": (-2.9671, 0.5236),
    "hip_yaw": (-2.7576, 2.7576), "knee": (-0.087267, 2.8798),
    "ankle_pitch": (-0.87267, 0.5236), "ankle_roll": (-0.2618, 0.2618),
    "waist_yaw": (-2.618, 2.618), "waist_roll": (-0.52, 0.52), "waist_pitch": (-0.52, 0.52),
    "shoulder_pitch": (-3.0892, 2.6704),
    "left_shoulder_roll": (-1.5882, 2.2515), "right_shoulder_roll": (-2.2515, 1.5882),
    "shoulder_yaw": (-2.618, 2.618), "elbow": (-1.0472, 2.0944),
    "wrist_roll": (-1.97222, 1.97222), "wrist_pitch": (-1.61443, 1.61443),
    "wrist_yaw": (-1.61443, 1.61443),
}

ACTION_SCALE_ALL_JOINTS = 0.25  # rad per unit action (unitree_rl_lab JointPositionAction)
ARMATURE = 0.01                 # kg m^2, every joint (Unitree's MJCF and unitree_rl_lab)

# Timing. PHYSICS_DT is the model's <option timestep> (the PD runs at this rate);
# unitree_rl_lab's policy runs at 50 Hz (sim dt 0.005 x decimation 4).
PHYSICS_DT = 0.002
POLICY_DT = 0.02

DEFAULT_JOINT_POS = np.array([_STAND_POSE.get(k, 0.0) for k in JOINT_KINDS])
KP = np.array([PD_GAINS[side_free_kind(n)][0] for n in JOINT_NAMES])
KD = np.array([PD_GAINS[side_free_kind(n)][1] for n in JOINT_NAMES])
TORQUE_LIMIT = np.array([TORQUE_LIMITS[side_free_kind(n)] for n in JOINT_NAMES])
ACTION_SCALE = np.full(len(JOINT_NAMES), ACTION_SCALE_ALL_JOINTS)
VELOCITY_LIMIT = np.array([VELOCITY_LIMITS[side_free_kind(n)] for n in JOINT_NAMES])
JOINT_RANGE = np.array([_RANGES[k] if k in _RANGES else _RANGES[side_free_kind(n)]
                        for k, n in zip(JOINT_KINDS, JOINT_NAMES)])

# Names in the MJCF that environments read.
ROOT_BODY = "pelvis"
FREE_JOINT = "floating_base_joint"
FEET_BODIES = ("left_ankle_roll_link", "right_ankle_roll_link")
HAND_BODIES = ("left_wrist_yaw_link", "right_wrist_yaw_link")  # carry the rubber hands
FLOOR_GEOM = "floor"
# Unitree's four sole spheres per foot (r = 5 mm); each has a <pair> with the floor.
FOOT_CONTACT_GEOMS = tuple(
    tuple(f"{side}_foot_{end}_{edge}" for end in ("heel", "toe") for edge in ("outer", "inner"))
    for side in ("left", "right"))
# Motion keypoints: the bodies that stand for a human's joints when a clip is retargeted
# to G1 and when tracking is scored (envs.motions, the mimic task). G1 has no head link.
KEYPOINT_BODIES = {
    "pelvis": "pelvis", "torso": "torso_link",
    **{f"{side}_{part}": f"{side}_{link}_link"
       for side in ("left", "right")
       for part, link in (("hip", "hip_roll"), ("knee", "knee"), ("foot", "ankle_roll"),
                          ("shoulder", "shoulder_roll"), ("elbow", "elbow"),
                          ("hand", "wrist_yaw"))},
}
SOLE_GEOMS = FOOT_CONTACT_GEOMS   # the geoms whose lowest point is the sole
# Box sites around each sole (their touch sensors); centre 5 mm above the sole.
FEET_SITES = ("left_foot_sole", "right_foot_sole")
IMU_SITE = "imu"
GYRO_SENSOR = "imu_gyro"            # angular velocity, IMU frame
ACCELEROMETER_SENSOR = "imu_acc"    # proper acceleration, IMU frame
ORIENTATION_SENSOR = "imu_quat"     # IMU orientation in the world frame (w, x, y, z)
LINVEL_SENSOR = "imu_linvel"        # velocimeter: linear velocity, IMU frame (privileged)
# touch sensors: summed normal force (N) of the sole contacts; > 0 means contact.
FOOT_CONTACT_SENSORS = ("left_foot_touch", "right_foot_touch")
STAND_KEYFRAME = "stand"

# Pelvis height (m) at which the lowest foot contact spheres touch the floor in the
# stand pose with the pelvis upright; scripts/build_g1_mjcf.py computes it by FK.
STAND_BASE_HEIGHT = 0.784202

# Policy-free stand gains (scripted stands, model tests). The deploy gains above cannot
# hold the stand pose without a policy: the body pivots on the ankles like an inverted
# pendulum (35.1 kg, CoM 0.67 m above the ankle axes: m g h = 231 N m/rad) against
# 2 x 40 N m/rad of ankle-pitch stiffness, so with ctrl = default pose the robot tips
# forward and leaves a 5 cm pelvis-height band after 0.95 s (the same in Unitree's own
# MJCF under the same PD); with stiffer ankles the torso then tips back over the waist
# pitch joint (kp 40). STAND_KP/KD are Unitree's FixStand state of the unitree_rl_lab
# deploy FSM (deploy/robots/g1_29dof/config/config.yaml: legs 100/100/100/150/40/40,
# waist 200, arms and wrists 40; kd 2/2/2/4/2/2, 5, 10) with one change of ours:
# ankle pitch kp 40 -> 300, kd 2 -> 5. In simulation ankle-pitch kp 200 still tips over
# within 5 s and 230..600 stand (pelvis within 6 mm of the keyframe height, leaning back
# 0.05..0.15 rad in a slow sway), so 300 leaves margin on both sides.
_STAND_GAINS: dict[str, tuple[float, float]] = {
    "hip_pitch": (100.0, 2.0), "hip_roll": (100.0, 2.0), "hip_yaw": (100.0, 2.0),
    "knee": (150.0, 4.0), "ankle_pitch": (300.0, 5.0), "ankle_roll": (40.0, 2.0),
    "waist_yaw": (200.0, 5.0), "waist_roll": (200.0, 5.0), "waist_pitch": (200.0, 5.0),
    **{k: (40.0, 10.0) for k in _ARM},
}
STAND_KP = np.array([_STAND_GAINS[side_free_kind(n)][0] for n in JOINT_NAMES])
STAND_KD = np.array([_STAND_GAINS[side_free_kind(n)][1] for n in JOINT_NAMES])

SPEC = RobotSpec(
    name="g1",
    xml_path=SCENE_XML,
    joint_names=JOINT_NAMES,
    default_joint_pos=DEFAULT_JOINT_POS,
    kp=KP,
    kd=KD,
    torque_limit=TORQUE_LIMIT,
    action_scale=ACTION_SCALE,
    root_body=ROOT_BODY,
    feet_bodies=FEET_BODIES,
    hand_bodies=HAND_BODIES,
    imu_site=IMU_SITE,
    gyro_sensor=GYRO_SENSOR,
    accelerometer_sensor=ACCELEROMETER_SENSOR,
    orientation_sensor=ORIENTATION_SENSOR,
    foot_contact_sensors=FOOT_CONTACT_SENSORS,
    stand_keyframe=STAND_KEYFRAME,
)
