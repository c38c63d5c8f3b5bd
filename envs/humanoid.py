"""Shared base of the MJX humanoid tasks: the robot model from robots/, the physics
backend (envs/physics.py), model indices, the template state, domain randomisation,
pushes, resets and episode bookkeeping, measurements and the Brax `Env` API. A task
(envs/velocity/) subclasses `HumanoidEnv` and adds its commands, observations, reward
table and the `reset` and `step` that compose them.

The env is a Brax `Env` for ONE environment (unbatched). Brax's wrappers drive it:
VmapWrapper / DomainRandomizationVmapWrapper (swaps `self.sys`, the MJX model, so every
physical parameter is read from `self.sys`), EpisodeWrapper (time-outs -> truncation),
AutoResetWrapper. `done` of this env means termination only (fall, non-finite state).
With `physics.impl='warp'` (MuJoCo Warp) the envs of a batch share one contact pool:
vmap the env that `for_batch(num_envs)` returns (pvp_jax.training.wrap_env does).

Conventions (documented decisions):
- Rewards: each term's weighted contribution is weight * term * ctrl_dt when
  `reward.scale_by_ctrl_dt` (legged_gym / Isaac Lab convention), else weight * term
  (`_weigh`). The weight is applied exactly once; `metrics['reward/<term>']` holds that
  contribution and `reward` is their sum.
- Episode start inside `step` is detected from `pipeline_state.time == 0`
  (`_is_first_step`): Brax's AutoResetWrapper restores only pipeline_state and obs (not
  info), so a task resets its own info there.
- A non-finite state is replaced by the stand pose and a fresh episode (`_finish_step`),
  so no NaN ever leaves the env.
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import math
from typing import Any

import jax
import jax.numpy as jp
import ml_collections
import mujoco
import numpy as np
from brax.envs import base as brax_base
from mujoco import mjx

from envs import physics, randomization, terrain
from envs.checks import check, fail
from envs.layout import ObsLayout
from robots.common import RobotSpec, joint_dof_indices, joint_qpos_indices

ROBOTS = ("oli", "g1")
METRIC_TERMINATIONS = ("termination/fall", "termination/nonfinite")
METRIC_BUFFER_OVERFLOW = "physics/buffer_overflow"


# ----------------------------------------------------------------------------- config

def default_config(robot: str, ctrl_dt: float, stand_height: float) -> dict[str, Any]:
  """The sections every humanoid task has; `stand_height` is the robot's pelvis height in
  its stand pose (scale of the fall threshold)."""
  return dict(
      robot=robot,
      ctrl_dt=ctrl_dt,
      sim_dt=0.002,
      physics=physics.default_physics_config(),
      action_clip=100.0,          # deploy clips actions and observations to +-100
      obs_clip=100.0,
      termination=dict(min_base_height=0.55 * stand_height, max_tilt=1.0),
      reset=dict(yaw_range=math.pi, joint_pos_noise=0.0),
      domain_randomization=randomization.default_randomization_config(),
      terrain=terrain.default_terrain_config(),
  )


def check_config(cfg: ml_collections.ConfigDict, max_fall_height: tuple[str, float]) -> None:
  """The sections of `default_config`; `max_fall_height` is the (key, value) of the
  height the fall threshold must stay below (the task's target base height)."""
  check(cfg.robot in ROBOTS, "robot", cfg.robot, f"one of {list(ROBOTS)}")
  check(cfg.sim_dt > 0, "sim_dt", cfg.sim_dt, "> 0")
  ratio = cfg.ctrl_dt / cfg.sim_dt if cfg.sim_dt > 0 else 0
  check(cfg.ctrl_dt >= cfg.sim_dt and abs(ratio - round(ratio)) < 1e-6, "ctrl_dt",
        cfg.ctrl_dt, f"a positive integer multiple of sim_dt={cfg.sim_dt}")
  physics.check_physics_config(cfg.physics)
  check(cfg.action_clip > 0, "action_clip", cfg.action_clip, "> 0")
  check(cfg.obs_clip > 0, "obs_clip", cfg.obs_clip, "> 0")
  t, (height_key, height) = cfg.termination, max_fall_height
  check(0 < t.min_base_height < height, "termination.min_base_height",
        t.min_base_height, f"(0, {height_key}={height})")
  check(0 < t.max_tilt < math.pi, "termination.max_tilt", t.max_tilt, "(0, pi) rad")
  check(0 <= cfg.reset.yaw_range <= math.pi, "reset.yaw_range", cfg.reset.yaw_range,
        "[0, pi]")
  check(cfg.reset.joint_pos_noise >= 0, "reset.joint_pos_noise", cfg.reset.joint_pos_noise,
        ">= 0")
  randomization.check_randomization_config(cfg.domain_randomization, cfg.ctrl_dt)
  terrain.check_terrain_config(cfg.terrain)


def check_reward_scales(scales: ml_collections.ConfigDict, positive: tuple[str, ...]) -> None:
  """`reward.scales`: the terms in `positive` are rewards (weight >= 0), the others
  non-negative penalties (weight <= 0)."""
  for k, w in scales.items():
    if k in positive:
      check(w >= 0, f"reward.scales.{k}", w, ">= 0 (a tracking reward)")
    else:
      check(w <= 0, f"reward.scales.{k}", w, "<= 0 (the term is a non-negative penalty)")


def check_soft_limits(cfg: ml_collections.ConfigDict, factor_keys: tuple[str, ...],
                      has_velocity_limits: bool) -> None:
  """The reward section's soft-limit factors (`factor_keys`, each in (0, 1]) and
  `reward.joint_vel_limit` (HumanoidEnv._soft_joint_limits reads them)."""
  r = cfg.reward
  for k in factor_keys:
    check(0 < r[k] <= 1, f"reward.{k}", r[k], "(0, 1]")
  check(r.joint_vel_limit > 0 or (r.joint_vel_limit == 0 and has_velocity_limits),
        "reward.joint_vel_limit", r.joint_vel_limit,
        "> 0 rad/s, or 0 when the robot publishes constants.VELOCITY_LIMIT"
        + ("" if has_velocity_limits else f" (robot {cfg.robot!r} does not)"))


def robot_module(name: str):
  """The module robots.<name> (its SPEC, and constants.VELOCITY_LIMIT where published)."""
  if name not in ROBOTS:
    fail("robot", name, f"one of {list(ROBOTS)}")
  return importlib.import_module(f"robots.{name}")


def yaw_quat(yaw: jax.Array) -> jax.Array:
  return jp.array([jp.cos(yaw / 2), 0.0, 0.0, jp.sin(yaw / 2)])


# --------------------------------------------------------------------------- env

class HumanoidEnv(brax_base.Env):
  """One robot of robots/ in MJX; a task subclass defines `_validate`, `_setup_task`,
  `_make_layouts`, `metric_names`, `reset` and `step`."""

  def __init__(self, config: ml_collections.ConfigDict):
    cfg = ml_collections.ConfigDict(config.to_dict())
    robot = robot_module(cfg.robot)
    spec: RobotSpec = robot.SPEC
    vel_limits = getattr(getattr(robot, "constants", None), "VELOCITY_LIMIT", None)
    self._validate(cfg, spec, vel_limits is not None)
    cfg.physics.impl = physics.resolve_impl(cfg.physics.impl, jax.default_backend(),
                                            physics.warp_installed())
    cfg.lock()
    self._cfg, self._spec = cfg, spec
    self._n_substeps = int(round(cfg.ctrl_dt / cfg.sim_dt))

    self._terrain = terrain.generate(cfg.terrain) if cfg.terrain.enabled else None
    scene = mujoco.MjSpec.from_file(str(spec.xml_path))
    physics.remove_unread_sensors(scene, (spec.gyro_sensor, *spec.foot_contact_sensors))
    if not cfg.physics.self_collisions:
      physics.remove_self_collision_pairs(scene)
    if self._terrain is None:
      mj_model = scene.compile()
    else:
      mj_model = terrain.rough_scene(scene, self._terrain)
    physics.apply_physics_options(mj_model, cfg)
    self._mj_model = mj_model
    self.sys = physics.put_model(mj_model, cfg.physics.impl)
    self._setup_indices(mj_model, spec, vel_limits)
    self._setup_task(mj_model)
    self._layouts = self._make_layouts()
    self._template = self._template_state(1)

  # -------------------------------------------------------------- task hooks

  def _validate(self, cfg: ml_collections.ConfigDict, spec: RobotSpec,
                has_velocity_limits: bool) -> None:
    """Fails fast on a config value out of range, naming the key (the task's checks
    include `check_config`)."""
    raise NotImplementedError

  def _setup_task(self, m: mujoco.MjModel) -> None:
    """The task's constants from the compiled model (after the indices)."""

  def _make_layouts(self) -> dict[str, ObsLayout]:
    raise NotImplementedError

  # -------------------------------------------------------------- construction

  def _setup_indices(self, m: mujoco.MjModel, spec: RobotSpec, vel_limits) -> None:
    cfg = self._cfg
    self._qpos_idx = jp.asarray(joint_qpos_indices(m, spec))
    self._qvel_idx = jp.asarray(joint_dof_indices(m, spec))
    joint_ids = [m.joint(n).id for n in spec.joint_names]
    act_joints = [int(m.actuator_trnid[i, 0]) for i in range(m.nu)]
    if act_joints != joint_ids:
      raise ValueError(f"{spec.name}: actuators must drive joint_names in order; "
                       f"actuator joints {act_joints} != {joint_ids}")
    self._nu = m.nu
    self._default_q = jp.asarray(spec.default_joint_pos, dtype=jp.float32)
    self._action_scale = jp.asarray(spec.action_scale, dtype=jp.float32)
    self._root = m.body(spec.root_body).id
    self._imu_site = m.site(spec.imu_site).id
    self._gyro_adr = int(m.sensor_adr[m.sensor(spec.gyro_sensor).id])
    self._contact_adr = jp.asarray([m.sensor_adr[m.sensor(s).id]
                                    for s in spec.foot_contact_sensors])
    self._joint_range = np.asarray(m.jnt_range[joint_ids])
    self._velocity_limit = vel_limits
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    if floor < 0:
      planes = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0 and
                m.geom_type[g] in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD)]
      if len(planes) != 1:
        raise ValueError(f"{spec.name}: cannot identify the floor geom")
      floor = planes[0]
    self._ids = randomization.model_ids(m, floor, self._root)
    self._nominal_base_mass = float(m.body_mass[self._root])
    self._nominal_base_ipos = jp.asarray(m.body_ipos[self._root], dtype=jp.float32)
    key = m.keyframe(spec.stand_keyframe)
    self._init_qpos = np.array(key.qpos)
    self._init_qpos[np.asarray(joint_qpos_indices(m, spec))] = spec.default_joint_pos
    feet = [m.body(b).id for b in spec.feet_bodies]
    self._feet = jp.asarray(feet)
    stand = mujoco.MjData(m)
    stand.qpos[:] = self._init_qpos
    mujoco.mj_kinematics(m, stand)   # the stand pose has its feet on the plane z = 0
    self._stand_feet_z = jp.asarray(stand.xpos[feet, 2], dtype=jp.float32)
    push = cfg.domain_randomization.push_interval_s
    self._push_steps = (int(round(push[0] / cfg.ctrl_dt)), int(round(push[1] / cfg.ctrl_dt)))
    if self._terrain is not None:
      self._heights = jp.asarray(self._terrain.heights, dtype=jp.float32)
      # [level, type] -> the world xyz of the tile's centre (its flat spawn pad)
      self._tile_xyz = jp.asarray(np.concatenate(
          [self._terrain.tile_centers, self._terrain.tile_center_heights[..., None]], -1),
          jp.float32)

  def _soft_joint_limits(self, pos_factor: float, vel_factor: float, vel_limit: float
                         ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(lower, upper, velocity) soft limits of the joints: each position range shrunk
    about its middle to `pos_factor` of it; the velocity limit (`vel_limit` rad/s, or
    the robot's VELOCITY_LIMIT when it is 0) times `vel_factor`."""
    mid = self._joint_range.mean(axis=1)
    half = 0.5 * (self._joint_range[:, 1] - self._joint_range[:, 0])
    limit = (np.asarray(self._velocity_limit) if vel_limit == 0
             else np.full(self._nu, vel_limit))
    return (jp.asarray(mid - pos_factor * half, dtype=jp.float32),
            jp.asarray(mid + pos_factor * half, dtype=jp.float32),
            jp.asarray(limit * vel_factor, dtype=jp.float32))

  def _spawn_qpos_np(self) -> np.ndarray:
    qpos = self._init_qpos.copy()
    if self._terrain is not None:
      qpos[:2] += self._terrain.tile_centers[0, 0]
      qpos[2] += self._terrain.tile_center_heights[0, 0]
    return qpos

  def for_batch(self, num_envs: int) -> "HumanoidEnv":
    """This env for a batch of `num_envs` envs: a copy with its own template state, so
    the env it was made from keeps its batch size. MJX-JAX keeps everything per env, but
    MuJoCo Warp keeps one contact pool for the whole batch."""
    env = copy.copy(self)
    env._template = self._template_state(num_envs)
    return env

  def _template_state(self, num_envs: int) -> mjx.Data:
    """The stand pose, forwarded by MuJoCo C: the structure every reset fills in, and the
    state that replaces a non-finite one."""
    m = self._mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = self._spawn_qpos_np()
    d.ctrl[:] = self._spec.default_joint_pos
    mujoco.mj_forward(m, d)
    return physics.put_data(m, d, self._cfg, num_envs)

  # -------------------------------------------------------------- Brax Env API

  @property
  def observation_size(self) -> dict[str, tuple[int]]:
    return {k: (v.size,) for k, v in self._layouts.items()}

  @property
  def action_size(self) -> int:
    return self._nu

  @property
  def backend(self) -> str:
    return "mjx"

  @property
  def dt(self) -> float:
    return self._cfg.ctrl_dt

  @property
  def obs_layout(self) -> dict[str, ObsLayout]:
    return dict(self._layouts)

  @property
  def config(self) -> ml_collections.ConfigDict:
    return self._cfg

  @property
  def mj_model(self) -> mujoco.MjModel:
    return self._mj_model

  @property
  def n_substeps(self) -> int:
    return self._n_substeps

  @property
  def randomization_fn(self):
    if not self._cfg.domain_randomization.enabled:
      return None
    return randomization.make_randomization_fn(self._cfg.domain_randomization, self._ids)

  @property
  def metric_names(self) -> tuple[str, ...]:
    """The termination metrics, and the buffer overflow on MuJoCo Warp; a task puts its
    own (rewards, KPIs) in front."""
    warp = (METRIC_BUFFER_OVERFLOW,) if self._cfg.physics.impl == "warp" else ()
    return METRIC_TERMINATIONS + warp

  # -------------------------------------------------------------- physics

  def ctrl_from_action(self, action: jax.Array) -> jax.Array:
    """Position targets of the actuators: default pose + scaled (clipped) action."""
    return self._default_q + action * self._action_scale

  def simulate(self, data: mjx.Data) -> mjx.Data:
    """The physics of one control step (n_substeps mjx.step with ctrl held); a
    subclass may replace it, e.g. by a MuJoCo C reference at another timestep.
    JAX's default matmul precision is TF32 on NVIDIA GPUs (not on the CPU, where the
    1 kHz check runs), so `physics.matmul_precision` can pin it for the step alone."""
    precision = self._cfg.physics.matmul_precision
    with (jax.default_matmul_precision(precision) if precision else contextlib.nullcontext()):
      return jax.lax.fori_loop(0, self._n_substeps, lambda _, d: mjx.step(self.sys, d), data)

  def _act(self, data: mjx.Data, action: jax.Array, info: dict[str, jax.Array],
           push_key: jax.Array) -> tuple[mjx.Data, jax.Array]:
    """One control step of the robot: the clipped action as position targets, after the
    push that is due (info['push_steps_left'] counts down). Returns the new state and
    the clipped action."""
    action = jp.clip(action, -self._cfg.action_clip, self._cfg.action_clip)
    data, info["push_steps_left"] = self._maybe_push(data, info["push_steps_left"], push_key)
    data = data.replace(ctrl=self.ctrl_from_action(action))
    return self.simulate(data), action

  def _sample_push_steps(self, key: jax.Array) -> jax.Array:
    return jax.random.randint(key, (), self._push_steps[0], self._push_steps[1] + 1)

  def _maybe_push(self, data: mjx.Data, steps_left: jax.Array, key: jax.Array):
    """Planar velocity kick of the base when the push countdown runs out."""
    dr = self._cfg.domain_randomization
    if not dr.enabled or dr.push_velocity == 0:
      return data, steps_left
    k_v, k_n = jax.random.split(key)
    push = steps_left <= 0
    kick = jax.random.uniform(k_v, (2,), minval=-dr.push_velocity, maxval=dr.push_velocity)
    qvel = data.qvel.at[0:2].add(jp.where(push, kick, 0.0))
    steps_left = jp.where(push, self._sample_push_steps(k_n), steps_left - 1)
    return data.replace(qvel=qvel), steps_left

  # -------------------------------------------------------------- episodes

  def _sample_spawn_tile(self, key: jax.Array) -> tuple[jax.Array, jax.Array] | None:
    """(level, type) of the spawn tile, uniform over the spawn levels' tiles; None on
    flat ground."""
    if self._terrain is None:
      return None
    num_types = self._tile_xyz.shape[1]
    flat = jax.random.randint(key, (), 0, (self._cfg.terrain.max_spawn_level + 1)
                              * num_types)
    return flat // num_types, flat % num_types

  def _reset_data(self, k_yaw, k_q, tile) -> mjx.Data:
    """The stand pose at a random yaw (reset.yaw_range) and joint offset
    (reset.joint_pos_noise), on `tile` when given, at rest."""
    cfg = self._cfg
    qpos = jp.asarray(self._init_qpos, dtype=jp.float32)
    yaw = jax.random.uniform(k_yaw, (), minval=-cfg.reset.yaw_range, maxval=cfg.reset.yaw_range)
    qpos = qpos.at[3:7].set(yaw_quat(yaw))
    noise = jax.random.uniform(k_q, (self._nu,), minval=-1.0, maxval=1.0)
    qpos = qpos.at[self._qpos_idx].add(cfg.reset.joint_pos_noise * noise)
    if tile is not None:  # (level, type)
      qpos = qpos.at[:3].add(self._tile_xyz[tile])
    data = self._template.replace(qpos=qpos, qvel=jp.zeros_like(self._template.qvel),
                                  ctrl=self._default_q, time=jp.zeros(()))
    # Kinematics suffice: the observation at rest needs poses only (gyro and base
    # velocity are 0, the template's contacts are those of the stand pose), and
    # mjx.step recomputes every derived quantity from qpos, qvel and ctrl. A full
    # mjx.forward here would double the reset's compile time on CPU.
    return mjx.kinematics(self.sys, data)

  def _is_first_step(self, data: mjx.Data) -> jax.Array:
    """At time 0: a fresh, auto-reset or replaced (non-finite) pipeline state."""
    return data.time < 0.5 * self._cfg.sim_dt

  def _fell(self, q: dict[str, jax.Array]) -> jax.Array:
    """Base below termination.min_base_height or tilted past termination.max_tilt."""
    t = self._cfg.termination
    return (q["base_height"] < t.min_base_height) | (
        q["projected_gravity"][2] > -math.cos(t.max_tilt))

  def _weigh(self, terms: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """Each term times its weight (reward.scales), and ctrl_dt when
    reward.scale_by_ctrl_dt."""
    r = self._cfg.reward
    dt_factor = self._cfg.ctrl_dt if r.scale_by_ctrl_dt else 1.0
    return {k: r.scales[k] * v * dt_factor for k, v in terms.items()}

  def _termination_metrics(self, data: mjx.Data, fall: jax.Array, finite: jax.Array
                           ) -> dict[str, jax.Array]:
    metrics = {"termination/fall": (fall & finite).astype(jp.float32),
               "termination/nonfinite": (~finite).astype(jp.float32)}
    if self._cfg.physics.impl == "warp":
      metrics[METRIC_BUFFER_OVERFLOW] = physics.buffer_overflow(data)
    return metrics

  def _finish_step(self, state: brax_base.State, data: mjx.Data, obs, reward: jax.Array,
                   fall: jax.Array, finite: jax.Array, metrics: dict[str, jax.Array],
                   info: dict[str, Any], fresh_obs, fresh_info: dict[str, jax.Array],
                   kept_metrics: tuple[str, ...] = ()) -> brax_base.State:
    """The step's new state. A non-finite one (`finite` False) is replaced by the stand
    pose (the template) with `fresh_obs` and the `fresh_info` entries, its reward and
    metrics zeroed but for the non-finite and overflow flags and `kept_metrics`."""
    pick = lambda a, b: jax.tree_util.tree_map(lambda x, y: jp.where(finite, x, y), a, b)
    data = data.where(~finite, self._template)  # MuJoCo Warp's contact pool stays as is
    obs = pick(obs, fresh_obs)
    info.update(pick({k: info[k] for k in fresh_info}, fresh_info))
    kept = ("termination/nonfinite", METRIC_BUFFER_OVERFLOW) + tuple(kept_metrics)
    metrics = {k: (v if k in kept else jp.where(finite, v, 0.0)) for k, v in metrics.items()}
    reward = jp.where(finite, reward, 0.0)
    done = (fall | ~finite).astype(jp.float32)
    return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done,
                         metrics=metrics, info=info)

  # -------------------------------------------------------------- measurements

  @staticmethod
  def _finite(data: mjx.Data) -> jax.Array:
    """Whether the state is finite (a diverged solver leaves NaN or inf)."""
    return jp.all(jp.isfinite(data.qpos)) & jp.all(jp.isfinite(data.qvel))

  def _terrain_height(self, xy: jax.Array) -> jax.Array:
    if self._terrain is None:
      return jp.zeros(xy.shape[:-1])
    t = self._terrain
    return terrain.height_at(self._heights, t.x0, t.y0, t.spacing, xy)

  def _measure(self, data: mjx.Data) -> dict[str, jax.Array]:
    """Noise-free quantities of the base and joints, body frame."""
    rot = data.xmat[self._root]
    pos = data.xpos[self._root]
    site_rot = data.site_xmat[self._imu_site]
    feet = data.xpos[self._feet]
    return dict(
        lin_vel=rot.T @ data.qvel[0:3],            # free joint: world-frame linear vel
        ang_vel=data.qvel[3:6],                    # free joint: body-frame angular vel
        gyro=data.sensordata[self._gyro_adr:self._gyro_adr + 3],
        projected_gravity=-site_rot[2, :],         # R^T (0, 0, -1) in the IMU frame
        base_height=pos[2] - self._terrain_height(pos[:2]),
        joint_pos=data.qpos[self._qpos_idx],
        joint_vel=data.qvel[self._qvel_idx],
        torque=data.actuator_force,
        feet_lift=feet[:, 2] - self._terrain_height(feet[:, :2]) - self._stand_feet_z,
        feet_contact=data.sensordata[self._contact_adr] > 0,   # spec.foot_contact_sensors
    )
