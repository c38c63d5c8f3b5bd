"""Robot models (LimX Oli, Unitree G1): they compile in MuJoCo and MJX, follow their
RobotSpec, match the vendors' kinematics and mass, stand on PD alone, and MJX agrees
with MuJoCo.

MJX on a CPU compiles slowly (~40 s per robot), so one jitted 100-step rollout serves
every MJX test of a robot (the model is an argument: new gains do not recompile).
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.util
import pathlib
import sys
import xml.etree.ElementTree as ET
from types import ModuleType

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from robots.common import RobotSpec, joint_dof_indices, joint_qpos_indices

ROBOTS = ("oli", "g1")
REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
OLI_VENDOR = pathlib.Path("robots") / "limx_oli_HU_D04_01"
G1_VENDOR = pathlib.Path("robots") / "unitree_g1_29dof"

ROLLOUT_STEPS = 100        # one jitted MJX scan; the 5 s stand chains 25 of them
STAND_STEPS = 2500         # 5 s at dt = 0.002
FK_SAMPLES = 20
FK_TOLERANCE_M = 1e-3


@dataclasses.dataclass(frozen=True)
class Robot:
  name: str
  package: ModuleType
  constants: ModuleType
  spec: RobotSpec
  model: mujoco.MjModel


def _import_robot(name: str) -> Robot:
  if importlib.util.find_spec(f"robots.{name}") is None:
    pytest.skip(f"robots/{name} does not exist yet (being written by another developer); "
                f"its cases run once `import robots.{name}` works")
  package = importlib.import_module(f"robots.{name}")
  constants = importlib.import_module(f"robots.{name}.constants")
  return Robot(name, package, constants, package.SPEC, package.load_model())


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> Robot:
  return _import_robot(request.param)


def _oli_vendor_model(shared_dir: pathlib.Path) -> mujoco.MjModel:
  """LimX's URDF as MuJoCo loads it (visuals and collisions stripped, fixed links fused
  into their parents), with a free joint on base_link like ours."""
  root = ET.parse(shared_dir / OLI_VENDOR / "HU_D04_01.urdf").getroot()
  for link in root.findall("link"):
    for tag in ("visual", "collision"):
      for element in link.findall(tag):
        link.remove(element)
  spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
  spec.body("base_link").add_freejoint()
  return spec.compile()


def _g1_vendor_model(shared_dir: pathlib.Path) -> mujoco.MjModel:
  """Unitree's own MJCF of the 29-DoF G1."""
  return mujoco.MjModel.from_xml_path(str(shared_dir / G1_VENDOR / "g1_29dof.xml"))


VENDOR_LOADERS = {"oli": _oli_vendor_model, "g1": _g1_vendor_model}


@pytest.fixture(scope="module")
def vendor(robot, shared_dir) -> mujoco.MjModel:
  return VENDOR_LOADERS[robot.name](shared_dir)


@pytest.fixture(scope="module")
def oli() -> Robot:
  return _import_robot("oli")


@pytest.fixture(scope="module")
def mjx_rollout():
  """Jitted ROLLOUT_STEPS MJX steps at fixed ctrl; returns the last state and per-step
  qpos, qvel, sensordata. Shared by every robot (one compile per robot's shapes)."""

  def rollout(mx, dx, ctrl):
    def step(dx, _):
      dx = mjx.step(mx, dx.replace(ctrl=ctrl))
      return dx, (dx.qpos, dx.qvel, dx.sensordata)
    return jax.lax.scan(step, dx, None, length=ROLLOUT_STEPS)

  return jax.jit(rollout)


# ---------------------------------------------------------------------------- helpers

def _key_id(model: mujoco.MjModel, spec: RobotSpec) -> int:
  key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, spec.stand_keyframe)
  assert key >= 0, f"{spec.name}: no keyframe {spec.stand_keyframe!r}"
  return key


def _stand_data(model: mujoco.MjModel, spec: RobotSpec) -> mujoco.MjData:
  data = mujoco.MjData(model)
  mujoco.mj_resetDataKeyframe(model, data, _key_id(model, spec))
  mujoco.mj_forward(model, data)
  return data


def _with_pd_gains(model: mujoco.MjModel, kp: np.ndarray, kd: np.ndarray) -> mujoco.MjModel:
  """Copy of `model` whose position servos use gains kp, kd (actuator order)."""
  model = copy.deepcopy(model)
  model.actuator_gainprm[:, 0] = kp
  model.actuator_biasprm[:, 1] = -kp
  model.actuator_biasprm[:, 2] = -kd
  return model


def _stand_model(robot: Robot) -> mujoco.MjModel:
  """The model with the robot's policy-free stand gains, STAND_KP/STAND_KD of its
  constants. Deploy (walking) gains are too soft for a PD-only stand on both robots: the
  body pivots on the ankles like an inverted pendulum whose gravity stiffness m g h_com
  exceeds the two ankles' kp (Oli: ~450 vs 2 x 93.65 N m/rad), so the robots tip over
  in 1-2 s without a policy. Stand gains are the vendor's stand controller (Oli:
  deploy_stand_joint_params.yaml)."""
  missing = [k for k in ("STAND_KP", "STAND_KD") if not hasattr(robot.constants, k)]
  if missing:
    pytest.skip(f"robots/{robot.name}/constants.py defines no {missing}: its deploy gains "
                "cannot hold a policy-free stand; add stand gains to run this check")
  kp, kd = np.asarray(robot.constants.STAND_KP), np.asarray(robot.constants.STAND_KD)
  assert kp.shape == kd.shape == (robot.spec.num_joints,)
  return _with_pd_gains(robot.model, kp, kd)


def _sensor_slice(model: mujoco.MjModel, name: str) -> slice:
  sensor = model.sensor(name)
  return slice(int(sensor.adr[0]), int(sensor.adr[0] + sensor.dim[0]))


def _relative_pose(model, data, root: str, body: str) -> tuple[np.ndarray, np.ndarray]:
  """Position and rotation of `body` in the frame of `root`."""
  r, b = model.body(root).id, model.body(body).id
  root_rot = data.xmat[r].reshape(3, 3)
  return (root_rot.T @ (data.xpos[b] - data.xpos[r]),
          root_rot.T @ data.xmat[b].reshape(3, 3))


def _tilt(quat: np.ndarray) -> np.ndarray:
  """Angle between the body z axis and the world z axis, for (..., 4) w-x-y-z quats."""
  w, x, y, z = np.moveaxis(np.asarray(quat, dtype=np.float64), -1, 0)
  return np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))


def _floor_geoms(model: mujoco.MjModel) -> list[int]:
  """Robot geoms that can touch the floor: floor pairs and contype/conaffinity matches."""
  floor = model.geom("floor").id
  geoms = set()
  for g1, g2 in zip(model.pair_geom1, model.pair_geom2):
    if floor in (g1, g2):
      geoms.add(int(g2 if g1 == floor else g1))
  for g in range(model.ngeom):
    if g != floor and model.geom_bodyid[g] != 0 and (
        model.geom_contype[g] & model.geom_conaffinity[floor]
        or model.geom_contype[floor] & model.geom_conaffinity[g]):
      geoms.add(g)
  return sorted(geoms)


def _lowest_point(model, data, geom: int) -> float:
  """World z of the lowest point of a box, sphere, capsule or (AABB of a) mesh geom."""
  size, rot = model.geom_size[geom], data.geom_xmat[geom].reshape(3, 3)
  z = data.geom_xpos[geom][2]
  kind = model.geom_type[geom]
  if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
    return z - size[0]
  if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
    return z - abs(rot[2, 2]) * size[1] - size[0]
  if kind == mujoco.mjtGeom.mjGEOM_BOX:
    return z - np.abs(rot[2]) @ size
  aabb = model.geom_aabb[geom]   # center (3), half sizes (3) in the geom frame
  return z + rot[2] @ aabb[:3] - np.abs(rot[2]) @ aabb[3:]


# ------------------------------------------------------------------- structure, vendor

def test_compiles_in_mujoco_and_mjx(robot):
  model = robot.model
  assert model.nq > 0 and model.nu > 0
  mx = mjx.put_model(model)    # raises NotImplementedError on any unsupported sensor etc.
  assert mx.nu == model.nu and mx.nsensor == model.nsensor


def test_dofs_and_actuators_follow_spec(robot):
  model, spec = robot.model, robot.spec
  n = spec.num_joints
  assert model.nu == n, f"{spec.name}: {model.nu} actuators, SPEC has {n} joints"
  assert (model.nq, model.nv) == (7 + n, 6 + n)
  assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
  assert model.body(int(model.jnt_bodyid[0])).name == spec.root_body
  actuated = [model.joint(int(j)).name for j in model.actuator_trnid[:, 0]]
  assert actuated == list(spec.joint_names), "actuators are not in SPEC (deploy) order"
  assert all(t == mujoco.mjtTrn.mjTRN_JOINT for t in model.actuator_trntype)
  hinge_ids = [model.joint(name).id for name in spec.joint_names]
  assert all(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in hinge_ids)
  # Every non-free DoF is one of SPEC's joints; the helpers map deploy order to qpos/qvel.
  np.testing.assert_array_equal(np.sort(joint_qpos_indices(model, spec)), np.arange(7, 7 + n))
  np.testing.assert_array_equal(np.sort(joint_dof_indices(model, spec)), np.arange(6, 6 + n))
  for array in (spec.default_joint_pos, spec.kp, spec.kd, spec.torque_limit,
                spec.action_scale):
    assert np.shape(array) == (n,)


def test_actuators_are_the_deploy_pd(robot):
  """force = kp (ctrl - q) - kd qdot clipped to the torque limit, at every physics step."""
  model, spec = robot.model, robot.spec
  np.testing.assert_allclose(model.actuator_gainprm[:, 0], spec.kp)
  np.testing.assert_allclose(model.actuator_biasprm[:, :3],
                             np.stack([np.zeros_like(spec.kp), -spec.kp, -spec.kd], axis=1))
  assert all(model.actuator_forcelimited), "actuator forces must be clipped"
  np.testing.assert_allclose(model.actuator_forcerange,
                             np.stack([-spec.torque_limit, spec.torque_limit], axis=1))
  assert all(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_NONE)
  for i, joint in enumerate(spec.joint_names):
    if model.actuator_ctrllimited[i]:   # allowed only as the joint's own range
      np.testing.assert_allclose(model.actuator_ctrlrange[i], model.joint(joint).range)
  # One step from a known state reproduces the deploy formula.
  data = _stand_data(model, spec)
  rng = np.random.default_rng(0)
  q_ids, v_ids = joint_qpos_indices(model, spec), joint_dof_indices(model, spec)
  data.qpos[q_ids] += rng.uniform(-0.3, 0.3, spec.num_joints)
  data.qvel[v_ids] = rng.uniform(-3.0, 3.0, spec.num_joints)
  data.ctrl[:] = spec.default_joint_pos
  mujoco.mj_forward(model, data)
  expected = np.clip(spec.kp * (data.ctrl - data.qpos[q_ids]) - spec.kd * data.qvel[v_ids],
                     -spec.torque_limit, spec.torque_limit)
  np.testing.assert_allclose(data.actuator_force, expected, rtol=1e-9, atol=1e-9)


def test_total_mass_matches_vendor(robot, vendor):
  ours, theirs = robot.model.body_mass.sum(), vendor.body_mass.sum()
  assert abs(ours - theirs) <= 0.01 * theirs, f"{robot.name}: {ours:.4f} kg vs {theirs:.4f} kg"


def test_forward_kinematics_matches_vendor(robot, vendor):
  """Feet and hands relative to the pelvis in 20 random joint configurations."""
  model, spec = robot.model, robot.spec
  data, vdata = mujoco.MjData(model), mujoco.MjData(vendor)
  ranges = np.array([model.joint(n).range for n in spec.joint_names])
  rng = np.random.default_rng(1)
  worst = 0.0
  for _ in range(FK_SAMPLES):
    q = rng.uniform(ranges[:, 0], ranges[:, 1])
    for m, d in ((model, data), (vendor, vdata)):
      d.qpos[:] = m.qpos0
      for name, angle in zip(spec.joint_names, q):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = angle
      mujoco.mj_kinematics(m, d)
    for body in (*spec.feet_bodies, *spec.hand_bodies):
      pos, rot = _relative_pose(model, data, spec.root_body, body)
      vpos, vrot = _relative_pose(vendor, vdata, spec.root_body, body)
      worst = max(worst, np.linalg.norm(pos - vpos))
      np.testing.assert_allclose(rot, vrot, atol=1e-4, err_msg=f"{body} orientation")
  assert worst <= FK_TOLERANCE_M, f"{robot.name}: worst foot/hand error {worst * 1e3:.3f} mm"


def test_sensors_read_the_imu(robot):
  """The SPEC's sensor names exist; gyro = site angular velocity, framequat = site
  orientation (what observations are built from)."""
  model, spec = robot.model, robot.spec
  types = {spec.gyro_sensor: mujoco.mjtSensor.mjSENS_GYRO,
           spec.accelerometer_sensor: mujoco.mjtSensor.mjSENS_ACCELEROMETER,
           spec.orientation_sensor: mujoco.mjtSensor.mjSENS_FRAMEQUAT}
  site = model.site(spec.imu_site).id
  for name, kind in types.items():
    assert int(model.sensor(name).type[0]) == int(kind), name
    assert model.sensor(name).objid[0] == site, f"{name} is not on the IMU site"
  for name in spec.foot_contact_sensors:   # contact (found count) or touch (normal force)
    assert int(model.sensor(name).type[0]) in (int(mujoco.mjtSensor.mjSENS_CONTACT),
                                               int(mujoco.mjtSensor.mjSENS_TOUCH)), name
  data = _stand_data(model, spec)
  data.qvel[:] = np.random.default_rng(2).normal(0.0, 0.5, model.nv)
  mujoco.mj_forward(model, data)
  velocity = np.zeros(6)
  mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, site, velocity, 1)
  np.testing.assert_allclose(data.sensordata[_sensor_slice(model, spec.gyro_sensor)],
                             velocity[:3], atol=1e-9)
  quat = np.zeros(4)
  mujoco.mju_mat2Quat(quat, data.site_xmat[site])
  sensed = data.sensordata[_sensor_slice(model, spec.orientation_sensor)]
  assert min(np.abs(sensed - quat).max(), np.abs(sensed + quat).max()) < 1e-9


def test_foot_contact_sensors(robot):
  model, spec = robot.model, robot.spec
  data = _stand_data(model, spec)
  standing = [data.sensordata[_sensor_slice(model, s)][0] for s in spec.foot_contact_sensors]
  assert all(v > 0 for v in standing), f"feet not in contact at stand: {standing}"
  data.qpos[2] += 0.05
  mujoco.mj_forward(model, data)
  lifted = [data.sensordata[_sensor_slice(model, s)][0] for s in spec.foot_contact_sensors]
  assert lifted == [0.0, 0.0], f"contact reported 5 cm above the floor: {lifted}"


def test_stand_keyframe(robot):
  """Default angles, level pelvis, soles resting on the floor (lowest point at z ~ 0)."""
  model, spec = robot.model, robot.spec
  key = _key_id(model, spec)
  qpos = model.key_qpos[key]
  np.testing.assert_allclose(qpos[joint_qpos_indices(model, spec)], spec.default_joint_pos)
  np.testing.assert_allclose(model.key_ctrl[key], spec.default_joint_pos)
  np.testing.assert_allclose(qpos[3:7], [1, 0, 0, 0])
  data = _stand_data(model, spec)
  geoms = _floor_geoms(model)
  assert geoms, f"{spec.name}: no robot geom can touch the floor"
  lowest = min(_lowest_point(model, data, g) for g in geoms)
  assert abs(lowest) < 2e-3, f"{spec.name}: lowest sole point at z = {lowest * 1e3:.2f} mm"


# ---------------------------------------------------------------------- standing, MJX

def _assert_stood(name: str, heights: np.ndarray, quats: np.ndarray, start: float, where: str):
  drift = np.abs(heights - start).max()
  assert drift < 0.05, f"{name} ({where}): pelvis height moved {drift:.3f} m (limit 0.05)"
  assert _tilt(quats).max() < 0.35, f"{name} ({where}): pelvis tilted {_tilt(quats).max():.2f} rad"


def test_stands_5s_in_mujoco(robot):
  model = _stand_model(robot)
  data = _stand_data(model, robot.spec)
  start = data.qpos[2]
  heights, quats = np.empty(STAND_STEPS), np.empty((STAND_STEPS, 4))
  for i in range(STAND_STEPS):
    mujoco.mj_step(model, data)
    heights[i], quats[i] = data.qpos[2], data.qpos[3:7]
  _assert_stood(robot.name, heights, quats, start, "MuJoCo")


def test_stands_5s_in_mjx(robot, mjx_rollout):
  model = _stand_model(robot)
  data = _stand_data(model, robot.spec)
  mx, dx = mjx.put_model(model), mjx.put_data(model, data)
  ctrl = jp.asarray(data.ctrl)
  heights, quats = [], []
  for _ in range(STAND_STEPS // ROLLOUT_STEPS):
    dx, (qpos, _, _) = mjx_rollout(mx, dx, ctrl)
    qpos = np.asarray(qpos)
    heights.append(qpos[:, 2])
    quats.append(qpos[:, 3:7])
  _assert_stood(robot.name, np.concatenate(heights), np.concatenate(quats), data.qpos[2], "MJX")
  assert mjx_rollout._cache_size() <= len(ROBOTS), "rollout recompiled for new gains"


def _perturbed_stand(robot: Robot) -> tuple[mujoco.MjModel, mujoco.MjData]:
  """Deploy model at stand, joints moving at ~0.2 rad/s and a constant action of up to
  +-0.5 (q_des = default + action * action_scale)."""
  model, spec = robot.model, robot.spec
  data = _stand_data(model, spec)
  rng = np.random.default_rng(3)
  data.qvel[joint_dof_indices(model, spec)] = rng.normal(0.0, 0.2, spec.num_joints)
  data.ctrl[:] = spec.default_joint_pos + rng.uniform(-0.5, 0.5, spec.num_joints) * spec.action_scale
  mujoco.mj_forward(model, data)
  return model, data


def _mujoco_rollout(model, data, steps=ROLLOUT_STEPS):
  qpos, qvel, sensordata = [], [], []
  for _ in range(steps):
    mujoco.mj_step(model, data)
    qpos.append(data.qpos.copy())
    qvel.append(data.qvel.copy())
    sensordata.append(data.sensordata.copy())
  return np.array(qpos), np.array(qvel), np.array(sensordata)


# MJX (float32) against MuJoCo (float64), 100 steps (0.2 s) from the same perturbed
# stand, both with the model's own solver settings. Two error sources:
#  - float32: ~1e-7 relative per operation, amplified a little by the contact solver
#    over 100 steps (Oli measured 2e-7 rad in qpos): allowance 1e-5.
#  - solver truncation: with iteration caps that stop the Newton solver before it
#    converges (G1: 5 iterations with joint frictionloss), each implementation stops at
#    a different point. Its scale is measured on MuJoCo itself, capped vs converged
#    (G1: 3.3e-4 rad, the size of its MJX difference; Oli: 0, it converges within its
#    caps); allowance 3x that.
# Velocities and sensors are derivatives of the same states and carry the contact
# impulses, the noisiest solver output; their fixed tolerances cover G1's measured
# 8e-3 rad/s (qvel), 4e-3 rad/s (gyro) and 0.11 m/s^2 (accelerometer) with margin.
# The qpos check can fail: 10% stiffer servos move MuJoCo's own trajectory by > 5x it.
FLOAT32_QPOS_ATOL = 1e-5   # m, quaternion units, rad
TRUNCATION_FACTOR = 3.0
QVEL_ATOL = 5e-2           # m/s, rad/s
GYRO_ATOL = 5e-2           # rad/s
ACCELEROMETER_ATOL = 0.5   # m/s^2


def _converged(model: mujoco.MjModel) -> mujoco.MjModel:
  model = copy.deepcopy(model)
  model.opt.iterations, model.opt.ls_iterations, model.opt.tolerance = 200, 100, 1e-12
  return model


def test_mjx_matches_mujoco_for_100_steps(robot, mjx_rollout):
  model, data = _perturbed_stand(robot)
  spec = robot.spec
  mx, dx = mjx.put_model(model), mjx.put_data(model, data)
  _, (qpos, qvel, sensordata) = mjx_rollout(mx, dx, jp.asarray(data.ctrl))
  qpos, qvel, sensordata = map(np.asarray, (qpos, qvel, sensordata))
  ref_qpos, ref_qvel, ref_sensordata = _mujoco_rollout(model, data)

  _, converged_data = _perturbed_stand(robot)
  converged_qpos, _, _ = _mujoco_rollout(_converged(model), converged_data)
  truncation = np.abs(converged_qpos - ref_qpos).max()
  qpos_atol = FLOAT32_QPOS_ATOL + TRUNCATION_FACTOR * truncation

  np.testing.assert_allclose(qpos, ref_qpos, atol=qpos_atol, rtol=0,
                             err_msg=f"solver truncation {truncation:.2e}")
  np.testing.assert_allclose(qvel, ref_qvel, atol=QVEL_ATOL, rtol=0)
  # Every sensor: MJX skips sensor types it cannot compute without an error, so
  # agreement with MuJoCo is what shows that it computes them.
  tolerances = {mujoco.mjtSensor.mjSENS_GYRO: GYRO_ATOL,
                mujoco.mjtSensor.mjSENS_ACCELEROMETER: ACCELEROMETER_ATOL,
                mujoco.mjtSensor.mjSENS_FRAMEQUAT: qpos_atol,
                mujoco.mjtSensor.mjSENS_VELOCIMETER: QVEL_ATOL,
                mujoco.mjtSensor.mjSENS_FRAMELINVEL: QVEL_ATOL,
                mujoco.mjtSensor.mjSENS_FRAMEANGVEL: GYRO_ATOL,
                mujoco.mjtSensor.mjSENS_FRAMEPOS: qpos_atol,
                mujoco.mjtSensor.mjSENS_FRAMEZAXIS: qpos_atol}
  flags = (mujoco.mjtSensor.mjSENS_CONTACT, mujoco.mjtSensor.mjSENS_TOUCH)
  for i in range(model.nsensor):
    name, kind = model.sensor(i).name, mujoco.mjtSensor(int(model.sensor_type[i]))
    s = _sensor_slice(model, name)
    if kind in flags:   # contact count / normal force: compare contact or not
      np.testing.assert_array_equal(sensordata[:, s] > 0, ref_sensordata[:, s] > 0,
                                    err_msg=f"{name}: contact flags differ")
    else:
      assert kind in tolerances, f"{name}: no MJX tolerance for sensor type {kind}"
      np.testing.assert_allclose(sensordata[:, s], ref_sensordata[:, s], rtol=0,
                                 atol=tolerances[kind], err_msg=name)
  stiff_model, stiff_data = _perturbed_stand(robot)
  stiff_model = _with_pd_gains(stiff_model, 1.1 * spec.kp, spec.kd)
  stiff_qpos, _, _ = _mujoco_rollout(stiff_model, stiff_data)
  assert np.abs(stiff_qpos - ref_qpos).max() > 5 * qpos_atol, "tolerance too loose to fail"


def test_mjx_foot_contact_sensors(robot, mjx_rollout):
  """MJX computes the foot contact sensors: zero in the air, set after touching down."""
  model, spec = robot.model, robot.spec
  data = _stand_data(model, spec)
  data.qpos[2] += 0.01
  mujoco.mj_forward(model, data)
  _, (_, _, sensordata) = mjx_rollout(mjx.put_model(model), mjx.put_data(model, data),
                                      jp.asarray(data.ctrl))
  for name in spec.foot_contact_sensors:
    found = np.asarray(sensordata)[:, _sensor_slice(model, name)][:, 0]
    assert found[0] == 0, f"{name}: contact 1 cm above the floor"
    assert found[-1] > 0, f"{name}: no contact after 0.2 s of falling 1 cm"


# ------------------------------------------------------------------------ Oli only

def test_oli_inertia_matches_urdf(oli, shared_dir):
  """Body by body: mass, centre of mass and full inertia of LimX's URDF (fixed links
  merged into their parents, as MuJoCo's URDF import fuses them)."""
  model, vendor = oli.model, _oli_vendor_model(shared_dir)
  assert model.nbody == vendor.nbody
  for b in range(1, vendor.nbody):
    name = vendor.body(b).name
    ours = model.body(name)
    np.testing.assert_allclose(ours.mass, vendor.body_mass[b], rtol=1e-9, err_msg=name)
    np.testing.assert_allclose(ours.ipos, vendor.body_ipos[b], atol=1e-9, err_msg=name)
    tensors = []
    for m, i in ((model, ours.id), (vendor, b)):
      rot = np.zeros(9)
      mujoco.mju_quat2Mat(rot, m.body_iquat[i])
      rot = rot.reshape(3, 3)
      tensors.append(rot @ np.diag(m.body_inertia[i]) @ rot.T)
    np.testing.assert_allclose(tensors[0], tensors[1], atol=1e-9, err_msg=name)
    parent = vendor.body(int(vendor.body_parentid[b])).name
    assert model.body(int(ours.parentid[0])).name == parent, name


def test_oli_armature_ranges_and_limits_from_vendor_files(oli, shared_dir):
  model, constants = oli.model, oli.constants
  srdf = ET.parse(shared_dir / OLI_VENDOR / "HU_D04_01.srdf").getroot()
  rotors = {j.get("name"): float(j.get("mass")) * float(j.get("gear_ratio")) ** 2
            for j in srdf.iter("joint") if j.get("gear_ratio")}
  urdf = ET.parse(shared_dir / OLI_VENDOR / "HU_D04_01.urdf").getroot()
  limits = {j.get("name"): j.find("limit").attrib for j in urdf.findall("joint")
            if j.get("type") == "revolute"}
  assert set(limits) == set(constants.JOINT_NAMES)
  for i, name in enumerate(constants.JOINT_NAMES):
    joint = model.joint(name)
    np.testing.assert_allclose(model.dof_armature[joint.dofadr[0]], rotors[name], rtol=1e-9)
    urdf_range = [float(limits[name]["lower"]), float(limits[name]["upper"])]
    np.testing.assert_allclose(joint.range, urdf_range, err_msg=name)
    np.testing.assert_allclose(constants.JOINT_RANGE[i], urdf_range, err_msg=name)
    assert constants.URDF_EFFORT_LIMIT[i] == float(limits[name]["effort"]), name
    assert constants.VELOCITY_LIMIT[i] == float(limits[name]["velocity"]), name
  assert np.all(model.dof_damping == 0) and np.all(model.dof_frictionloss == 0)
  assert model.opt.timestep == constants.PHYSICS_DT == 0.002
  assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


def _import_script(name: str):
  sys.path.insert(0, str(REPO_ROOT / "scripts"))
  try:
    return importlib.import_module(name)
  finally:
    sys.path.remove(str(REPO_ROOT / "scripts"))


def test_oli_xml_is_the_generator_output(shared_dir):
  """robots/oli/oli.xml is exactly what scripts/build_oli_mjcf.py makes of LimX's files."""
  build = _import_script("build_oli_mjcf")
  from robots.oli import constants
  xml, height = build.build_mjcf(shared_dir / OLI_VENDOR / "HU_D04_01.urdf",
                                 shared_dir / OLI_VENDOR / "HU_D04_01.srdf")
  assert xml == constants.ROBOT_XML.read_text(), "rerun scripts/build_oli_mjcf.py"
  assert height == constants.STAND_BASE_HEIGHT


def test_g1_xml_is_the_generator_output(shared_dir):
  """robots/g1/{g1,scene}.xml are exactly what scripts/build_g1_mjcf.py makes of Unitree's
  MJCF (the generator also checks that the visual geoms add no mass)."""
  build = _import_script("build_g1_mjcf")
  from robots.g1 import constants
  robot_xml, scene_xml, height = build.build_mjcf(shared_dir / G1_VENDOR / "g1_29dof.xml")
  assert robot_xml == constants.ROBOT_XML.read_text(), "rerun scripts/build_g1_mjcf.py"
  assert scene_xml == constants.SCENE_XML.read_text(), "rerun scripts/build_g1_mjcf.py"
  assert height == constants.STAND_BASE_HEIGHT


def test_oli_stand_height(oli):
  model, constants = oli.model, oli.constants
  data = _stand_data(model, oli.spec)
  assert data.qpos[2] == constants.STAND_BASE_HEIGHT
  lowest = min(_lowest_point(model, data, model.geom(g).id) for g in constants.FEET_GEOMS)
  assert abs(lowest) <= 1e-5
  assert 0.85 < constants.STAND_BASE_HEIGHT < 0.95   # facts: pelvis ~0.90 m above the soles


def test_oli_contacts_are_explicit_pairs(oli):
  model, constants = oli.model, oli.constants
  assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
  assert all(model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH for g in range(model.ngeom))
  pairs = {frozenset((model.geom(int(a)).name, model.geom(int(b)).name)): p
           for p, (a, b) in enumerate(zip(model.pair_geom1, model.pair_geom2))}
  assert _floor_geoms(model) == sorted(model.geom(g).id for g in constants.FEET_GEOMS)
  for foot in constants.FEET_GEOMS:
    p = pairs[frozenset((foot, constants.FLOOR_GEOM))]
    assert model.pair_dim[p] == 3 and model.pair_friction[p][0] == 1.0
    assert model.geom(foot).type[0] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(model.geom(foot).size, [0.125, 0.047, 0.01])  # URDF box / 2
  self_pairs = [k for k in pairs if constants.FLOOR_GEOM not in k]
  assert len(self_pairs) == 5 and frozenset(("left_shin", "right_shin")) in self_pairs
  assert model.npair == 7


def test_oli_legs_cannot_pass_through_each_other(oli):
  """Legs swung inwards (hip roll, toes turned in by hip yaw) touch through every
  self-collision pair: thighs, shins, feet and shin-foot."""
  model, spec = oli.model, oli.spec
  poses = ({"left_hip_roll_joint": -0.3, "right_hip_roll_joint": 0.3},
           {"left_hip_roll_joint": -0.1, "right_hip_roll_joint": 0.1,
            "left_hip_yaw_joint": 0.5, "right_hip_yaw_joint": -0.5})
  touching = set()
  for pose in poses:
    data = _stand_data(model, spec)
    data.qpos[2] += 0.3     # in the air: only self-contacts
    for name, angle in pose.items():
      data.qpos[model.jnt_qposadr[model.joint(name).id]] = angle
    mujoco.mj_forward(model, data)
    touching |= {frozenset((model.geom(int(c.geom[0])).name, model.geom(int(c.geom[1])).name))
                 for c in data.contact[:data.ncon]}
  self_pairs = {frozenset((model.geom(int(a)).name, model.geom(int(b)).name))
                for a, b in zip(model.pair_geom1, model.pair_geom2)
                if oli.constants.FLOOR_GEOM not in (model.geom(int(a)).name,
                                                    model.geom(int(b)).name)}
  assert touching == self_pairs, sorted(map(sorted, touching))


def test_oli_mesh_dir_adds_visual_meshes_only(oli, shared_dir):
  mesh_dir = shared_dir / OLI_VENDOR / "meshes"
  meshed = oli.package.load_model(mesh_dir=mesh_dir)
  model = oli.model
  new = np.flatnonzero(meshed.geom_type == mujoco.mjtGeom.mjGEOM_MESH)
  assert meshed.ngeom == model.ngeom + len(new)
  assert meshed.nmesh == len(oli.constants.MESH_FILES) == len(new) == 32
  assert np.all(meshed.geom_group[new] == 1)
  assert np.all(meshed.geom_contype == 0) and np.all(meshed.geom_conaffinity == 0)
  for field in ("body_mass", "body_inertia", "body_ipos", "body_pos", "dof_armature"):
    np.testing.assert_array_equal(getattr(meshed, field), getattr(model, field), err_msg=field)
  assert {meshed.body(int(meshed.geom_bodyid[g])).name for g in new} == set(
      oli.constants.MESH_FILES)


def test_oli_mesh_dir_is_validated(oli, tmp_path):
  with pytest.raises(ValueError, match="mesh_dir"):
    oli.package.load_model(mesh_dir=tmp_path / "absent")
  with pytest.raises(FileNotFoundError, match="base_link.STL"):
    oli.package.load_model(mesh_dir=tmp_path)


def test_oli_soft_joint_range(oli):
  constants = oli.constants
  soft = constants.soft_joint_range(0.9)
  assert np.all(soft[:, 0] > constants.JOINT_RANGE[:, 0])
  assert np.all(soft[:, 1] < constants.JOINT_RANGE[:, 1])
  np.testing.assert_allclose(constants.soft_joint_range(1.0), constants.JOINT_RANGE)
  with pytest.raises(ValueError, match="factor"):
    constants.soft_joint_range(1.5)
