"""MJX velocity-tracking tasks: LimX-Oli-31dof-Velocity (flat), LimX-Oli-31dof-Velocity-
Rough (heightfield) and Unitree-G1-29dof-Velocity. One task class, parametrised by the
robot's RobotSpec and a ConfigDict.

The env is a Brax `Env` for ONE environment (unbatched). Brax's wrappers drive it:
VmapWrapper / DomainRandomizationVmapWrapper (swaps `self.sys`, the MJX model, so every
physical parameter is read from `self.sys`), EpisodeWrapper (time-outs -> truncation),
AutoResetWrapper. `done` of this env means termination only (fall, non-finite state).
With `physics.impl='warp'` (MuJoCo Warp) the envs of a batch share one contact pool:
vmap the env that `for_batch(num_envs)` returns (pvp_jax.training.wrap_env does).

Conventions (documented decisions):
- Rewards: each term's weighted contribution is weight * term * ctrl_dt when
  `reward.scale_by_ctrl_dt` (default; legged_gym / Isaac Lab convention, which the
  paper's weights follow), else weight * term. The weight is applied exactly once;
  `metrics['reward/<term>']` holds that contribution and `reward` is their sum.
- Base height is a penalty (weight -0.5) on (h - h*)^2; the table's +0.5 would reward
  leaving the target. Action smoothness uses the second difference a_t - 2a_{t-1} + a_{t-2}.
  Two terms beyond the table weigh 0 by default: `termination` (a fall cost) and
  `feet_phase` (feet lift to the observed gait clock, scored at the clock's phase after
  the step; the left foot at the phase, the right one `gait.offset` later).
- Episode start inside `step` is detected from `pipeline_state.time == 0`: Brax's
  AutoResetWrapper restores only pipeline_state and obs (not info), so the env resets its
  own info (last actions, command timer, gait phase) there and takes the command from the
  restored observation, i.e. the command the policy saw at reset.
- Terrain curriculum (`terrain.curriculum`, on for the rough task): info keeps each
  env's level and type across episodes (AutoResetWrapper leaves info alone), and the
  first step of an episode moves the restored spawn state onto the tile of the level
  that the last episode earned.
- Observation noise is uniform, in physical units, applied before the observation scales,
  to the proprioceptive state only; the privileged state is noise-free but uses the same
  scales, so its proprioceptive part equals the noise-free proprio frame (PvP's o in s).
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import math
import re
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jp
import ml_collections
import mujoco
import numpy as np
from brax.envs import base as brax_base
from mujoco import mjx
try:
  from mujoco.mjx import warp as mjx_warp
except ImportError:  # MJX before 3.3.5 has no Warp backend
  mjx_warp = None

from envs import randomization, rewards, terrain
from envs.layout import ObsLayout
from envs.registry import register
from robots.common import RobotSpec, joint_dof_indices, joint_qpos_indices

ROBOTS = ("oli", "g1")
FRAME_TERMS = ("base_ang_vel", "projected_gravity", "velocity_commands", "joint_pos",
               "joint_vel", "actions")
GAIT_SIZE = 5
MASS_OFFSETS_SIZE = 4  # base mass offset (kg) + base CoM offset (m, 3)
FEET_PHASE_MIN_COMMAND = 0.01  # |command| above which a motion is commanded
METRIC_KPIS = ("kpi/lin_vel_error", "kpi/ang_vel_error", "kpi/base_speed", "kpi/command_speed")
METRIC_TERMINATIONS = ("termination/fall", "termination/nonfinite")
METRIC_TERRAIN_LEVEL = "curriculum/terrain_level"
# folded into the step's key for the curriculum's draw: the other draws stay as they are
CURRICULUM_RNG_STREAM = 0x7E11


# ----------------------------------------------------------------------------- config

def _reward_scales() -> dict[str, float]:
  return dict(tracking_lin_vel=1.0, tracking_ang_vel=0.5, base_height=-0.5,
              lin_vel_z=-2e-3, ang_vel_xy=-0.15, action_smoothness=-2.5e-3,
              joint_vel=-1e-3, joint_acc=-5e-7, joint_deviation=-0.1,
              joint_power=-2.5e-7, joint_torque=-4e-7, joint_pos_limits=-0.2,
              joint_vel_limits=-0.025, termination=0.0, feet_phase=0.0)


def base_config(robot: str, ctrl_dt: float, stand_height: float,
                joint_vel_limit: float) -> ml_collections.ConfigDict:
  """Defaults shared by the velocity tasks; `stand_height` is the robot's pelvis height
  in its stand pose (target of the base-height penalty, scale of the fall threshold)."""
  return ml_collections.ConfigDict(dict(
      robot=robot,
      ctrl_dt=ctrl_dt,
      sim_dt=0.002,
      # MuJoCo solver settings applied to the robot model (the speed levers of
      # docs/benchmarks.md); None keeps the robot file's value.
      physics=dict(iterations=ml_collections.config_dict.placeholder(int),
                   ls_iterations=ml_collections.config_dict.placeholder(int),
                   cone="pyramidal", jacobian="auto", impl="jax",
                   self_collisions=True,    # False keeps only the floor <pair>s
                   # matmul precision of the MJX step (a jax.default_matmul_precision
                   # value, e.g. "highest": full float32 instead of TF32 on NVIDIA GPUs);
                   # None keeps the process's JAX setting
                   matmul_precision=ml_collections.config_dict.placeholder(str),
                   # MuJoCo Warp (impl="warp") preallocates contacts (one pool shared
                   # by the batch) and constraint rows per env; None: the bound the
                   # model's collision pairs allow (warp_buffer_sizes)
                   warp_contacts_per_env=ml_collections.config_dict.placeholder(int),
                   warp_constraints_per_env=ml_collections.config_dict.placeholder(int)),
      action_clip=100.0,          # deploy clips actions and observations to +-100
      obs_clip=100.0,
      history_length=5,           # proprio frames, newest first
      gait_obs=True,              # False drops the gait term (510 = LimX's released input)
      gait=dict(base_frequency=0.8, frequency_per_vx=0.15, offset=0.5, height=0.12),
      obs_scales=dict(base_lin_vel=1.0, base_ang_vel=0.25, projected_gravity=1.0,
                      velocity_commands=1.0, joint_pos=1.0, joint_vel=0.05),
      noise=dict(enabled=True, base_ang_vel=0.2, projected_gravity=0.05, joint_pos=0.01,
                 joint_vel=1.5),
      privileged=dict(feet_contact=False, friction=False, mass_offsets=False,
                      height_samples=False),
      command=dict(resample_time=10.0, lin_vel_x=(-0.5, 1.0), lin_vel_y=(-0.3, 0.3),
                   ang_vel_yaw=(-1.0, 1.0), standing_fraction=0.1),
      reward=dict(scales=_reward_scales(), scale_by_ctrl_dt=True,
                  tracking_lin_vel_sigma=0.35, tracking_ang_vel_sigma=0.35,
                  feet_phase_sigma=0.07,    # m; 2 sigma^2 = 0.01 m^2, as Playground's
                  base_height_target=stand_height,
                  soft_joint_pos_limit_factor=0.9, soft_joint_vel_limit_factor=0.9,
                  joint_vel_limit=joint_vel_limit,   # 0: the robot's VELOCITY_LIMIT
                  # regular expressions (Isaac Lab style, full match) of the joints
                  # whose deviation is penalised; empty: all joints
                  joint_deviation_joints=()),
      termination=dict(min_base_height=0.55 * stand_height, max_tilt=1.0),
      reset=dict(yaw_range=math.pi, joint_pos_noise=0.0),
      domain_randomization=randomization.default_randomization_config(),
      terrain=terrain.default_terrain_config(),
  ))


def oli_flat_config() -> ml_collections.ConfigDict:
  from robots.oli import constants
  return base_config("oli", 0.01, float(constants.STAND_BASE_HEIGHT), 0.0)


def oli_rough_config() -> ml_collections.ConfigDict:
  cfg = oli_flat_config()
  cfg.terrain.enabled = True
  cfg.terrain.curriculum = True
  cfg.terrain.max_spawn_level = 2   # the first levels; the curriculum takes envs higher
  cfg.privileged.height_samples = True
  return cfg


def g1_flat_config() -> ml_collections.ConfigDict:
  from robots.g1 import constants
  cfg = base_config("g1", 0.02, float(constants.STAND_BASE_HEIGHT), 0.0)
  # A faster clock than Oli's (LimX's 0.8 Hz): at 0.8 + 0.15 |vx| Hz a G1 walking at
  # 1 m/s would take 0.53 m steps. 1.25 + 0.25 |vx| spans MuJoCo Playground's G1 range
  # (1.25-1.5 Hz): 0.33 m steps at 1 m/s.
  cfg.gait.base_frequency, cfg.gait.frequency_per_vx = 1.25, 0.25
  return cfg


PHYSICS_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
                 "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
PHYSICS_JACOBIANS = {"auto": mujoco.mjtJacobian.mjJAC_AUTO,
                     "dense": mujoco.mjtJacobian.mjJAC_DENSE,
                     "sparse": mujoco.mjtJacobian.mjJAC_SPARSE}
PHYSICS_MATMUL_PRECISIONS = ("default", "high", "highest", "tensorfloat32", "float32")


def resolve_jacobian(name: str, backend: str) -> mujoco.mjtJacobian:
  """physics.jacobian -> MuJoCo's enum. 'auto' is MuJoCo's choice (dense below 60 DoF)
  except on XLA:CPU, where sparse is faster (16 Oli envs: 2,141 vs 1,707 env steps/s)
  and avoids a deadlock: with dense, jaxlib 0.10's batched LAPACK Cholesky (mass matrix
  and solver Hessian factorised concurrently) blocks every CPU pool thread from 64 envs."""
  if name == "auto" and backend == "cpu":
    return mujoco.mjtJacobian.mjJAC_SPARSE
  return PHYSICS_JACOBIANS[name]


def resolve_impl(name: str, backend: str, warp: bool, num_devices: int = 1) -> str:
  """physics.impl -> 'jax' or 'warp'. 'auto' is MuJoCo Warp on one GPU (Oli training
  2.8x, G1 4.9x MJX-JAX's env steps/s, docs/benchmarks.md) and MJX-JAX elsewhere: on a
  CPU Warp matches it but runs 10x slower, and over several devices Warp's contact pool
  (one array for the whole batch) does not shard (the trainer passes its device count).
  A GPU without warp-lang falls back with a notice (warp-lang is a dependency, so that
  is a broken install)."""
  if name != "auto":
    return name
  if backend != "gpu" or num_devices > 1:
    return "jax"
  if not warp:
    print("[pvp_jax] physics.impl='auto': warp-lang does not load, so MJX-JAX runs "
          "(about 3x slower on a GPU; pip install -e . installs MuJoCo Warp)")
    return "jax"
  return "warp"


def remove_self_collision_pairs(scene: mujoco.MjSpec) -> None:
  """Deletes the explicit contact pairs that do not involve the floor (the robots
  collide through <pair>s only), in place: a speed lever (fewer constraint rows)."""
  floor = terrain.floor_geom_name(scene)
  for pair in list(scene.pairs):
    if floor not in (pair.geomname1, pair.geomname2):
      scene.delete(pair)


def remove_unread_sensors(scene: mujoco.MjSpec, read: Sequence[str]) -> None:
  """Deletes the sensors the task does not read, in place. MJX evaluates every sensor at
  every substep, and an accelerometer alone adds a full RNE pass (rne_postconstraint):
  Oli physics-only +15% on the CPU without it, the same trajectory."""
  for sensor in list(scene.sensors):
    if sensor.name not in read:
      scene.delete(sensor)


def apply_physics_options(mj_model: mujoco.MjModel, cfg: ml_collections.ConfigDict) -> None:
  """Timestep and solver settings of the task config, on the MuJoCo model (so the MJX
  model and a MuJoCo C reference built from it agree)."""
  ph = cfg.physics
  mj_model.opt.timestep = cfg.sim_dt
  if ph.iterations is not None:
    mj_model.opt.iterations = ph.iterations
  if ph.ls_iterations is not None:
    mj_model.opt.ls_iterations = ph.ls_iterations
  mj_model.opt.cone = PHYSICS_CONES[ph.cone]
  mj_model.opt.jacobian = resolve_jacobian(ph.jacobian, jax.default_backend())
  if not mj_model.dof_damping.any():
    # MuJoCo C skips Euler's implicit damping when no DoF is damped; MJX 3.17 does not
    # (one more mass-matrix factorisation and solve per substep, same result up to
    # rounding), so it is switched off here: Oli physics-only +3-5% on the CPU.
    mj_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP


def warp_installed() -> bool:
  """Whether physics.impl='warp' can run: MJX with its Warp backend and warp-lang."""
  return mjx_warp is not None and bool(mjx_warp.WARP_INSTALLED)


_G = mujoco.mjtGeom
# The most contacts MuJoCo's collision function returns for a pair of these geom types;
# any other pair (a heightfield, meshes) may return up to mjMAXCONPAIR.
_PAIR_CONTACTS = {
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_SPHERE}): 1,
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_CAPSULE}): 2,
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_BOX}): 4,
    frozenset({_G.mjGEOM_SPHERE}): 1,
    frozenset({_G.mjGEOM_SPHERE, _G.mjGEOM_CAPSULE}): 1,
    frozenset({_G.mjGEOM_CAPSULE}): 2,
}


def warp_buffer_sizes(m: mujoco.MjModel, cfg: ml_collections.ConfigDict) -> tuple[int, int]:
  """(contacts, constraint rows) per env that MuJoCo Warp preallocates: the config's
  values, else the bound of the model's explicit <pair>s (the robot files collide only
  through them), limited joints, friction-loss DoFs and equalities. Overflowing either
  drops physics silently, so the env reports `physics/buffer_overflow`."""
  ph = cfg.physics
  if np.any(m.geom_contype | m.geom_conaffinity) and ph.warp_contacts_per_env is None:
    raise ValueError("physics.warp_contacts_per_env=None: the model also collides through "
                     "contype/conaffinity, which has no bound here; set it explicitly")
  # At least 2 per env: Brax's AutoResetWrapper leaves a leaf alone whose leading
  # dimension differs from the batch's, which is what keeps the pool out of its resets.
  contacts = ph.warp_contacts_per_env or max(2, sum(
      _PAIR_CONTACTS.get(frozenset({m.geom_type[m.pair_geom1[p]], m.geom_type[m.pair_geom2[p]]}),
                         mujoco.mjMAXCONPAIR) for p in range(m.npair)))
  dims = [int(d) for d in m.pair_dim] or [3]
  rows_per_contact = max(2 * (d - 1) if ph.cone == "pyramidal" and d > 1 else d for d in dims)
  other_rows = int(m.jnt_limited.sum()) + int((m.dof_frictionloss > 0).sum()) + 6 * m.neq
  rows = ph.warp_constraints_per_env or contacts * rows_per_contact + other_rows
  return int(contacts), int(rows)


# --------------------------------------------------------------------- validation

def _fail(key: str, value: Any, allowed: str) -> None:
  raise ValueError(f"velocity config: {key}={value!r} is out of range; allowed: {allowed}")


def joint_pattern_matches(patterns: Sequence[str], joint_names: Sequence[str]) -> np.ndarray:
  """[pattern, joint] booleans: which joints each regular expression fully matches."""
  return np.array([[re.fullmatch(p, n) is not None for n in joint_names] for p in patterns],
                  dtype=bool).reshape(len(patterns), len(joint_names))


def _check(cond: bool, key: str, value: Any, allowed: str) -> None:
  if not cond:
    _fail(key, value, allowed)


def _check_range(key: str, value: Any, lower: float | None = None) -> None:
  ok = (isinstance(value, (tuple, list)) and len(value) == 2
        and all(isinstance(v, (int, float)) for v in value) and value[0] <= value[1])
  if ok and lower is not None:
    ok = value[0] >= lower
  _check(ok, key, value, "a pair (low, high) with low <= high"
         + (f" and low >= {lower}" if lower is not None else ""))


def validate_config(cfg: ml_collections.ConfigDict, spec: RobotSpec,
                    has_velocity_limits: bool) -> None:
  """Fails fast, naming the key, the value and the allowed range."""
  _check(cfg.robot in ROBOTS, "robot", cfg.robot, f"one of {list(ROBOTS)}")
  _check(cfg.sim_dt > 0, "sim_dt", cfg.sim_dt, "> 0")
  ratio = cfg.ctrl_dt / cfg.sim_dt if cfg.sim_dt > 0 else 0
  _check(cfg.ctrl_dt >= cfg.sim_dt and abs(ratio - round(ratio)) < 1e-6, "ctrl_dt",
         cfg.ctrl_dt, f"a positive integer multiple of sim_dt={cfg.sim_dt}")
  ph = cfg.physics
  for k in ("iterations", "ls_iterations"):
    _check(ph[k] is None or (isinstance(ph[k], int) and ph[k] >= 1), f"physics.{k}", ph[k],
           "None (the robot file's) or an integer >= 1")
  _check(ph.cone in PHYSICS_CONES, "physics.cone", ph.cone, f"one of {list(PHYSICS_CONES)}")
  _check(ph.jacobian in PHYSICS_JACOBIANS, "physics.jacobian", ph.jacobian,
         f"one of {list(PHYSICS_JACOBIANS)}")
  _check(isinstance(ph.self_collisions, bool), "physics.self_collisions", ph.self_collisions,
         "True or False")
  _check(ph.impl in ("auto", "jax", "warp"), "physics.impl", ph.impl,
         "'auto' (Warp on a GPU, else MJX-JAX), 'jax' or 'warp' (needs warp-lang)")
  if ph.impl == "warp" and not warp_installed():
    _fail("physics.impl", ph.impl, "'jax', or 'warp' once warp-lang, a dependency of "
          "pvp_jax, loads (pip install -e .; MuJoCo Warp needs mujoco-mjx[warp])")
  for k, low in (("warp_contacts_per_env", 2), ("warp_constraints_per_env", 1)):
    _check(ph[k] is None or (isinstance(ph[k], int) and ph[k] >= low), f"physics.{k}",
           ph[k], f"None (the model's bound) or an integer >= {low}")
  _check(ph.matmul_precision is None or ph.matmul_precision in PHYSICS_MATMUL_PRECISIONS,
         "physics.matmul_precision", ph.matmul_precision,
         f"None (JAX's setting) or one of {list(PHYSICS_MATMUL_PRECISIONS)}")
  _check(cfg.action_clip > 0, "action_clip", cfg.action_clip, "> 0")
  _check(cfg.obs_clip > 0, "obs_clip", cfg.obs_clip, "> 0")
  _check(isinstance(cfg.history_length, int) and cfg.history_length >= 1,
         "history_length", cfg.history_length, "an integer >= 1")
  _check(cfg.gait.base_frequency > 0, "gait.base_frequency", cfg.gait.base_frequency, "> 0")
  _check(cfg.gait.frequency_per_vx >= 0, "gait.frequency_per_vx", cfg.gait.frequency_per_vx,
         ">= 0")
  _check(0 <= cfg.gait.offset <= 1, "gait.offset", cfg.gait.offset, "[0, 1]")
  _check(cfg.gait.height >= 0, "gait.height", cfg.gait.height, ">= 0")
  for k, v in cfg.obs_scales.items():
    _check(v > 0, f"obs_scales.{k}", v, "> 0")
  for k, v in cfg.noise.items():
    if k != "enabled":
      _check(v >= 0, f"noise.{k}", v, ">= 0")
  c = cfg.command
  _check(c.resample_time >= cfg.ctrl_dt, "command.resample_time", c.resample_time,
         f">= ctrl_dt={cfg.ctrl_dt}")
  for k in ("lin_vel_x", "lin_vel_y", "ang_vel_yaw"):
    _check_range(f"command.{k}", c[k])
  _check(0 <= c.standing_fraction <= 1, "command.standing_fraction", c.standing_fraction,
         "[0, 1]")
  r = cfg.reward
  positive = ("tracking_lin_vel", "tracking_ang_vel", "feet_phase")
  for k, w in r.scales.items():
    if k in positive:
      _check(w >= 0, f"reward.scales.{k}", w, ">= 0 (a tracking reward)")
    else:
      _check(w <= 0, f"reward.scales.{k}", w, "<= 0 (the term is a non-negative penalty)")
  for k in ("tracking_lin_vel_sigma", "tracking_ang_vel_sigma", "feet_phase_sigma"):
    _check(r[k] > 0, f"reward.{k}", r[k], "> 0")
  _check(r.base_height_target > 0, "reward.base_height_target", r.base_height_target, "> 0")
  for k in ("soft_joint_pos_limit_factor", "soft_joint_vel_limit_factor"):
    _check(0 < r[k] <= 1, f"reward.{k}", r[k], "(0, 1]")
  _check(r.joint_vel_limit > 0 or (r.joint_vel_limit == 0 and has_velocity_limits),
         "reward.joint_vel_limit", r.joint_vel_limit,
         "> 0 rad/s, or 0 when the robot publishes constants.VELOCITY_LIMIT"
         + ("" if has_velocity_limits else f" (robot {cfg.robot!r} does not)"))
  patterns = tuple(r.joint_deviation_joints)
  try:
    matches = joint_pattern_matches(patterns, spec.joint_names)
  except (re.error, TypeError) as e:
    _fail("reward.joint_deviation_joints", patterns,
          f"regular expressions ({getattr(e, 'pattern', patterns)!r}: {e})")
  for pattern, row in zip(patterns, matches):
    _check(row.any(), "reward.joint_deviation_joints", patterns,
           f"regular expressions that each fully match a joint name of {spec.name} "
           f"({pattern!r} matches none): {list(spec.joint_names)}")
  t = cfg.termination
  _check(0 < t.min_base_height < r.base_height_target, "termination.min_base_height",
         t.min_base_height, f"(0, reward.base_height_target={r.base_height_target})")
  _check(0 < t.max_tilt < math.pi, "termination.max_tilt", t.max_tilt, "(0, pi) rad")
  _check(0 <= cfg.reset.yaw_range <= math.pi, "reset.yaw_range", cfg.reset.yaw_range,
         "[0, pi]")
  _check(cfg.reset.joint_pos_noise >= 0, "reset.joint_pos_noise", cfg.reset.joint_pos_noise,
         ">= 0")
  d = cfg.domain_randomization
  _check_range("domain_randomization.floor_friction", d.floor_friction, lower=1e-3)
  _check_range("domain_randomization.link_mass_scale", d.link_mass_scale, lower=1e-3)
  _check_range("domain_randomization.base_mass_offset", d.base_mass_offset)
  _check_range("domain_randomization.base_com_offset", d.base_com_offset)
  _check_range("domain_randomization.kp_scale", d.kp_scale, lower=1e-3)
  _check_range("domain_randomization.kd_scale", d.kd_scale, lower=0.0)
  _check_range("domain_randomization.push_interval_s", d.push_interval_s, lower=cfg.ctrl_dt)
  _check(d.push_velocity >= 0, "domain_randomization.push_velocity", d.push_velocity, ">= 0")
  tr = cfg.terrain
  _check(not cfg.privileged.height_samples or tr.enabled, "privileged.height_samples",
         cfg.privileged.height_samples, "False unless terrain.enabled")
  _check(not tr.curriculum or tr.enabled, "terrain.curriculum", tr.curriculum,
         "False unless terrain.enabled")
  if tr.enabled:
    bad = [k for k in tr.types if k not in terrain.TERRAIN_TYPES]
    _check(len(tr.types) >= 1 and not bad, "terrain.types", tuple(tr.types),
           f"a non-empty subset of {list(terrain.TERRAIN_TYPES)}")
    _check(isinstance(tr.num_levels, int) and tr.num_levels >= 1, "terrain.num_levels",
           tr.num_levels, "an integer >= 1")
    _check(tr.horizontal_scale > 0, "terrain.horizontal_scale", tr.horizontal_scale, "> 0")
    _check(0 < tr.platform_size < tr.tile_size, "terrain.platform_size", tr.platform_size,
           f"(0, terrain.tile_size={tr.tile_size})")
    _check(tr.border >= 0, "terrain.border", tr.border, ">= 0")
    _check(tr.max_slope >= 0, "terrain.max_slope", tr.max_slope, ">= 0")
    _check_range("terrain.step_height", tr.step_height, lower=0.0)
    _check(tr.step_width > 0, "terrain.step_width", tr.step_width, "> 0")
    _check_range("terrain.noise_amplitude", tr.noise_amplitude, lower=0.0)
    _check(0 <= tr.max_spawn_level < tr.num_levels, "terrain.max_spawn_level",
           tr.max_spawn_level, f"[0, terrain.num_levels-1={tr.num_levels - 1}]")
    for k in ("scan_x", "scan_y"):
      v = tr[k]
      _check(len(v) == 3 and v[0] <= v[1] and int(v[2]) >= 1, f"terrain.{k}", v,
             "(start, stop, count) with start <= stop and count >= 1")


# ----------------------------------------------------------------------- helpers

def _robot_module(name: str):
  if name not in ROBOTS:
    _fail("robot", name, f"one of {list(ROBOTS)}")
  return importlib.import_module(f"robots.{name}")


def _yaw_quat(yaw: jax.Array) -> jax.Array:
  return jp.array([jp.cos(yaw / 2), 0.0, 0.0, jp.sin(yaw / 2)])


def _uniform(key: jax.Array, shape, bounds) -> jax.Array:
  return jax.random.uniform(key, shape, minval=bounds[0], maxval=bounds[1])


# --------------------------------------------------------------------------- env

class VelocityEnv(brax_base.Env):
  """Velocity tracking for one robot; see the module docstring for conventions."""

  def __init__(self, config: ml_collections.ConfigDict):
    cfg = ml_collections.ConfigDict(config.to_dict())
    robot = _robot_module(cfg.robot)
    spec: RobotSpec = robot.SPEC
    vel_limits = getattr(getattr(robot, "constants", None), "VELOCITY_LIMIT", None)
    validate_config(cfg, spec, vel_limits is not None)
    cfg.physics.impl = resolve_impl(cfg.physics.impl, jax.default_backend(), warp_installed())
    cfg.lock()
    self._cfg, self._spec = cfg, spec
    self._n_substeps = int(round(cfg.ctrl_dt / cfg.sim_dt))

    self._terrain = terrain.generate(cfg.terrain) if cfg.terrain.enabled else None
    scene = mujoco.MjSpec.from_file(str(spec.xml_path))
    remove_unread_sensors(scene, (spec.gyro_sensor, *spec.foot_contact_sensors))
    if not cfg.physics.self_collisions:
      remove_self_collision_pairs(scene)
    if self._terrain is None:
      mj_model = scene.compile()
    else:
      mj_model = terrain.rough_scene(scene, self._terrain)
    apply_physics_options(mj_model, cfg)
    self._mj_model = mj_model
    self.sys = mjx.put_model(mj_model, impl=cfg.physics.impl)
    if cfg.physics.impl == "warp":
      # MuJoCo Warp printf's from the GPU, per env and substep, whenever a solver cap
      # or a buffer is hit; the fast physics hits its caps by design, and buffer
      # overflows are reported as physics/buffer_overflow instead
      self.sys = self.sys.tree_replace({"opt._impl.warn_overflow": 0})
    self._setup_indices(mj_model, spec, vel_limits)
    self._layouts = self._make_layouts()
    self._template = self._template_state(1)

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
    rng = m.jnt_range[joint_ids]
    mid, half = rng.mean(axis=1), 0.5 * (rng[:, 1] - rng[:, 0])
    f = cfg.reward.soft_joint_pos_limit_factor
    self._soft_lower = jp.asarray(mid - f * half, dtype=jp.float32)
    self._soft_upper = jp.asarray(mid + f * half, dtype=jp.float32)
    limit = (np.asarray(vel_limits) if cfg.reward.joint_vel_limit == 0
             else np.full(m.nu, cfg.reward.joint_vel_limit))
    self._soft_vel_limit = jp.asarray(limit * cfg.reward.soft_joint_vel_limit_factor,
                                      dtype=jp.float32)
    patterns = tuple(cfg.reward.joint_deviation_joints)
    self._deviation_mask = jp.asarray(
        joint_pattern_matches(patterns, spec.joint_names).any(axis=0) if patterns
        else np.ones(len(spec.joint_names)), dtype=jp.float32)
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
    self._resample_steps = int(round(cfg.command.resample_time / cfg.ctrl_dt))
    push = cfg.domain_randomization.push_interval_s
    self._push_steps = (int(round(push[0] / cfg.ctrl_dt)), int(round(push[1] / cfg.ctrl_dt)))
    self._curriculum = bool(cfg.terrain.enabled and cfg.terrain.curriculum)
    if self._terrain is not None:
      self._heights = jp.asarray(self._terrain.heights, dtype=jp.float32)
      self._scan = jp.asarray(terrain.scan_points(cfg.terrain), dtype=jp.float32)
      # [level, type] -> the world xyz of the tile's centre (its flat spawn pad)
      self._tile_xyz = jp.asarray(np.concatenate(
          [self._terrain.tile_centers, self._terrain.tile_center_heights[..., None]], -1),
          jp.float32)

  def _make_layouts(self) -> dict[str, ObsLayout]:
    cfg, n = self._cfg, self._nu
    sizes = dict(base_ang_vel=3, projected_gravity=3, velocity_commands=3, joint_pos=n,
                 joint_vel=n, actions=n)
    frame = [(t, sizes[t]) for t in FRAME_TERMS]
    state = [(f"{t}@{k}", s) for k in range(cfg.history_length) for t, s in frame]
    if cfg.gait_obs:
      state.append(("gait", GAIT_SIZE))
    priv = [("base_lin_vel", 3)] + frame + [("gait", GAIT_SIZE)]
    p = cfg.privileged
    if p.feet_contact:
      priv.append(("feet_contact", len(self._spec.foot_contact_sensors)))
    if p.friction:
      priv.append(("friction", 1))
    if p.mass_offsets:
      priv.append(("mass_offsets", MASS_OFFSETS_SIZE))
    if p.height_samples:
      priv.append(("height_samples", int(self._scan.shape[0])))
    self._frame_size = sum(s for _, s in frame)
    return {"state": ObsLayout.of(state), "privileged_state": ObsLayout.of(priv)}

  def _spawn_qpos_np(self) -> np.ndarray:
    qpos = self._init_qpos.copy()
    if self._terrain is not None:
      qpos[:2] += self._terrain.tile_centers[0, 0]
      qpos[2] += self._terrain.tile_center_heights[0, 0]
    return qpos

  def for_batch(self, num_envs: int) -> "VelocityEnv":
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
    if self._cfg.physics.impl == "jax":
      return mjx.put_data(m, d, impl="jax")
    contacts, rows = warp_buffer_sizes(m, self._cfg)
    _check(contacts >= d.ncon, "physics.warp_contacts_per_env", contacts,
           f">= {d.ncon} (the stand pose's contacts)")
    _check(rows >= d.nefc, "physics.warp_constraints_per_env", rows,
           f">= {d.nefc} (the stand pose's constraint rows)")
    return mjx.put_data(m, d, impl="warp", naconmax=contacts * num_envs, njmax=rows)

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
    warp = ("physics/buffer_overflow",) if self._cfg.physics.impl == "warp" else ()
    curriculum = (METRIC_TERRAIN_LEVEL,) if self._curriculum else ()
    return (tuple(f"reward/{t}" for t in rewards.REWARD_TERMS) + METRIC_KPIS
            + METRIC_TERMINATIONS + warp + curriculum)

  def reset(self, rng: jax.Array) -> brax_base.State:
    rng, k_cmd, k_yaw, k_q, k_tile, k_push, k_noise = jax.random.split(rng, 7)
    tile = None
    if self._terrain is not None:  # uniform over the spawn levels' tiles
      num_types = self._tile_xyz.shape[1]
      flat = jax.random.randint(k_tile, (), 0, (self._cfg.terrain.max_spawn_level + 1)
                                * num_types)
      tile = (flat // num_types, flat % num_types)
    data = self._reset_data(k_yaw, k_q, tile)
    command = self.sample_command(k_cmd)
    info = self._episode_info(rng, command)
    info["push_steps_left"] = self._sample_push_steps(k_push)
    if self._curriculum:  # an env keeps its terrain type; the curriculum moves its level
      info.update(terrain_level=tile[0], terrain_type=tile[1], origin_xy=data.qpos[:2],
                  walked=jp.zeros(()), commanded_distance=jp.zeros(()))
    obs = self._initial_obs(data, command, k_noise)
    metrics = {k: jp.zeros(()) for k in self.metric_names}
    return brax_base.State(data, obs, jp.zeros(()), jp.zeros(()), metrics, info)

  def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
    cfg = self._cfg
    data0 = state.pipeline_state
    info = dict(state.info)
    if self._curriculum:
      info, data0 = self._advance_terrain_level(info, data0)
    info = self._restart_info_if_first(info, state.obs, data0)
    rng, k_push, k_cmd, k_noise, k_reset_cmd, k_reset_noise = jax.random.split(info["rng"], 6)
    action = jp.clip(action, -cfg.action_clip, cfg.action_clip)
    data, info["push_steps_left"] = self._maybe_push(data0, info["push_steps_left"], k_push)
    data = data.replace(ctrl=self.ctrl_from_action(action))
    data = self.simulate(data)

    command = info["command"]
    q = self._measure(data)
    fall = (q["base_height"] < cfg.termination.min_base_height) | (
        q["projected_gravity"][2] > -math.cos(cfg.termination.max_tilt))
    # The gait clock advances with the physics, so the feet are rewarded against the
    # phase of the state they reached (the phase the next observation shows).
    freq = self._gait_frequency(command)
    info["gait_phase"] = jp.mod(info["gait_phase"] + freq * cfg.ctrl_dt, 1.0)
    terms = self._reward_terms(q, data0.qvel[self._qvel_idx], command, action,
                               info["last_action"], info["last_last_action"], fall,
                               info["gait_phase"])
    dt_factor = cfg.ctrl_dt if cfg.reward.scale_by_ctrl_dt else 1.0
    weighted = {k: cfg.reward.scales[k] * v * dt_factor for k, v in terms.items()}
    reward = sum(weighted.values())
    finite = jp.all(jp.isfinite(data.qpos)) & jp.all(jp.isfinite(data.qvel))

    # Next command and action memory.
    left = info["command_steps_left"] - 1
    resample = left <= 0
    info["command"] = jp.where(resample, self.sample_command(k_cmd), command)
    info["command_steps_left"] = jp.where(resample, self._resample_steps, left)
    info["last_last_action"] = info["last_action"]
    info["last_action"] = action
    info["rng"] = rng
    if self._curriculum:
      info["walked"] = jp.linalg.norm(data.qpos[:2] - info["origin_xy"])
      info["commanded_distance"] = (info["commanded_distance"]
                                    + jp.linalg.norm(command[:2]) * cfg.ctrl_dt)
    obs = self._observe(data, info, state.obs["state"], k_noise)

    metrics = {f"reward/{k}": v for k, v in weighted.items()}
    metrics["kpi/lin_vel_error"] = jp.linalg.norm(q["lin_vel"][:2] - command[:2])
    metrics["kpi/ang_vel_error"] = jp.abs(q["ang_vel"][2] - command[2])
    # planar speeds (body frame): a standing policy has a tracking error near the command
    # speed and a base speed near 0; a walking one a base speed near the command's
    metrics["kpi/base_speed"] = jp.linalg.norm(q["lin_vel"][:2])
    metrics["kpi/command_speed"] = jp.linalg.norm(command[:2])
    metrics["termination/fall"] = (fall & finite).astype(jp.float32)
    metrics["termination/nonfinite"] = (~finite).astype(jp.float32)
    if self._cfg.physics.impl == "warp":
      # MuJoCo Warp's overflow bits, set since the episode began; the solver's
      # iteration caps are reached by design, and a bad qacc is a non-finite state
      flags = mjx_warp.mjwp_types.OverflowType
      buffers = flags.ALL & ~(flags.ITERATIONS | flags.LS_ITERATIONS | flags.BADQACC)
      overflow = data._impl.overflow & int(buffers)  # noqa: SLF001
      metrics["physics/buffer_overflow"] = jp.any(overflow != 0).astype(jp.float32)
    if self._curriculum:
      metrics[METRIC_TERRAIN_LEVEL] = info["terrain_level"].astype(jp.float32)

    # A non-finite state is replaced by the stand pose and a fresh episode, so no NaN
    # ever leaves the env.
    fresh_cmd = self.sample_command(k_reset_cmd)
    fresh = self._episode_info(rng, fresh_cmd)
    fresh_obs = self._initial_obs(self._template, fresh_cmd, k_reset_noise)
    pick = lambda a, b: jax.tree_util.tree_map(lambda x, y: jp.where(finite, x, y), a, b)
    data = data.where(~finite, self._template)  # MuJoCo Warp's contact pool stays as is
    obs = pick(obs, fresh_obs)
    info.update(pick({k: info[k] for k in fresh}, fresh))
    if self._curriculum:  # the stand pose's episode counts as neither walked nor failed
      info["walked"], info["commanded_distance"] = pick(
          (info["walked"], info["commanded_distance"]), (jp.zeros(()), jp.zeros(())))
    metrics = {k: (v if k in ("termination/nonfinite", "physics/buffer_overflow",
                              METRIC_TERRAIN_LEVEL)
                   else jp.where(finite, v, 0.0))
               for k, v in metrics.items()}
    reward = jp.where(finite, reward, 0.0)
    done = (fall | ~finite).astype(jp.float32)
    return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done,
                         metrics=metrics, info=info)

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

  # -------------------------------------------------------------- episode state

  def _episode_info(self, rng: jax.Array, command: jax.Array) -> dict[str, jax.Array]:
    zeros = jp.zeros(self._nu)
    return dict(rng=rng, command=command, last_action=zeros, last_last_action=zeros,
                command_steps_left=jp.asarray(self._resample_steps, jp.int32),
                gait_phase=jp.zeros(()))

  def _is_first_step(self, data: mjx.Data) -> jax.Array:
    """At time 0: a fresh, auto-reset or replaced (non-finite) pipeline state."""
    return data.time < 0.5 * self._cfg.sim_dt

  def _restart_info_if_first(self, info, obs, data) -> dict[str, jax.Array]:
    """At an episode's first step restart its info; the command is the one in the
    (restored) observation."""
    first = self._is_first_step(data)
    cmd = (obs["privileged_state"][self._layouts["privileged_state"].slice("velocity_commands")]
           / self._cfg.obs_scales.velocity_commands)
    restarted = self._episode_info(info["rng"], cmd)
    for k, v in restarted.items():
      info[k] = jp.where(first, v, info[k])
    return info

  def _advance_terrain_level(self, info, data) -> tuple[dict[str, jax.Array], mjx.Data]:
    """At an episode's first step: the env's next terrain level from the episode that
    just ended (terrain.next_level), and the restored spawn state moved onto that
    level's tile. The restored state stands on the tile that reset() drew (a replaced
    non-finite one on the first tile); its offset from the stand pose tells which. The
    first observation, restored with the state, still scans the old tile: one step of
    the critic's input per episode."""
    tr, first = self._cfg.terrain, self._is_first_step(data)
    key = jax.random.fold_in(info["rng"], CURRICULUM_RNG_STREAM)
    random_level = jax.random.randint(key, (), 0, tr.num_levels)
    level = terrain.next_level(info["terrain_level"], info["walked"],
                               info["commanded_distance"], tr.tile_size, tr.num_levels,
                               random_level)
    level = jp.where(first, level, info["terrain_level"])
    on_tile = data.qpos[:3] - jp.asarray(self._init_qpos[:3], jp.float32)
    shift = self._tile_xyz[level, info["terrain_type"]] - on_tile
    qpos = data.qpos.at[:3].add(jp.where(first, shift, 0.0))
    zero = jp.zeros(())
    info.update(terrain_level=level,
                origin_xy=jp.where(first, qpos[:2], info["origin_xy"]),
                walked=jp.where(first, zero, info["walked"]),
                commanded_distance=jp.where(first, zero, info["commanded_distance"]))
    return info, data.replace(qpos=qpos)

  def _reset_data(self, k_yaw, k_q, tile) -> mjx.Data:
    cfg = self._cfg
    qpos = jp.asarray(self._init_qpos, dtype=jp.float32)
    yaw = jax.random.uniform(k_yaw, (), minval=-cfg.reset.yaw_range, maxval=cfg.reset.yaw_range)
    qpos = qpos.at[3:7].set(_yaw_quat(yaw))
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

  def sample_command(self, key: jax.Array) -> jax.Array:
    c = self._cfg.command
    kx, ky, kz, ks = jax.random.split(key, 4)
    cmd = jp.array([_uniform(kx, (), c.lin_vel_x), _uniform(ky, (), c.lin_vel_y),
                    _uniform(kz, (), c.ang_vel_yaw)])
    standing = jax.random.uniform(ks) < c.standing_fraction
    return jp.where(standing, jp.zeros(3), cmd)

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

  # -------------------------------------------------------------- measurements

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
    )

  def _reward_terms(self, q, last_qvel, command, action, last_action,
                    last_last_action, fall, gait_phase) -> dict[str, jax.Array]:
    r, g = self._cfg.reward, self._cfg.gait
    feet_gait_phase = jp.mod(gait_phase + jp.array([0.0, g.offset]), 1.0)
    return dict(
        tracking_lin_vel=rewards.tracking_lin_vel(q["lin_vel"], command,
                                                  r.tracking_lin_vel_sigma),
        tracking_ang_vel=rewards.tracking_ang_vel(q["ang_vel"], command,
                                                  r.tracking_ang_vel_sigma),
        base_height=rewards.base_height(q["base_height"], r.base_height_target),
        lin_vel_z=rewards.lin_vel_z(q["lin_vel"]),
        ang_vel_xy=rewards.ang_vel_xy(q["ang_vel"]),
        action_smoothness=rewards.action_smoothness(action, last_action, last_last_action),
        joint_vel=rewards.joint_vel(q["joint_vel"]),
        joint_acc=rewards.joint_acc(q["joint_vel"], last_qvel, self._cfg.ctrl_dt),
        joint_deviation=rewards.joint_deviation(q["joint_pos"], self._default_q,
                                                self._deviation_mask),
        joint_power=rewards.joint_power(q["torque"], q["joint_vel"]),
        joint_torque=rewards.joint_torque(q["torque"]),
        joint_pos_limits=rewards.joint_pos_limits(q["joint_pos"], self._soft_lower,
                                                  self._soft_upper),
        joint_vel_limits=rewards.joint_vel_limits(q["joint_vel"], self._soft_vel_limit),
        termination=rewards.termination(fall),
        feet_phase=rewards.feet_phase(q["feet_lift"], feet_gait_phase, g.height,
                                      r.feet_phase_sigma,
                                      jp.linalg.norm(command) > FEET_PHASE_MIN_COMMAND),
    )

  # -------------------------------------------------------------- observations

  def _gait_frequency(self, command: jax.Array) -> jax.Array:
    g = self._cfg.gait
    return g.base_frequency + g.frequency_per_vx * jp.abs(command[0])

  def _gait(self, command: jax.Array, phase: jax.Array) -> jax.Array:
    g = self._cfg.gait
    angle = 2 * jp.pi * phase
    return jp.stack([self._gait_frequency(command), jp.asarray(g.offset, jp.float32),
                     jp.asarray(g.height, jp.float32), jp.sin(angle), jp.cos(angle)])

  def _frame(self, q, command, last_action, noise_key=None) -> jax.Array:
    """One proprio frame (FRAME_TERMS order, scaled); uniform noise when a key is given."""
    cfg = self._cfg
    s, nz = cfg.obs_scales, cfg.noise
    ang, grav = q["gyro"], q["projected_gravity"]
    jpos, jvel = q["joint_pos"] - self._default_q, q["joint_vel"]
    if noise_key is not None and nz.enabled:
      k1, k2, k3, k4 = jax.random.split(noise_key, 4)
      u = lambda k, x, a: x + a * jax.random.uniform(k, x.shape, minval=-1.0, maxval=1.0)
      ang, grav = u(k1, ang, nz.base_ang_vel), u(k2, grav, nz.projected_gravity)
      jpos, jvel = u(k3, jpos, nz.joint_pos), u(k4, jvel, nz.joint_vel)
    return jp.concatenate([ang * s.base_ang_vel, grav * s.projected_gravity,
                           command * s.velocity_commands, jpos * s.joint_pos,
                           jvel * s.joint_vel, last_action])

  def _privileged(self, data, q, info) -> jax.Array:
    cfg = self._cfg
    parts = [q["lin_vel"] * cfg.obs_scales.base_lin_vel,
             self._frame(q, info["command"], info["last_action"]),
             self._gait(info["command"], info["gait_phase"])]
    p = cfg.privileged
    if p.feet_contact:
      parts.append((data.sensordata[self._contact_adr] > 0).astype(jp.float32))
    if p.friction:
      parts.append(self.sys.geom_friction[self._ids.floor_geom, 0:1])
    if p.mass_offsets:
      parts.append(jp.concatenate([
          (self.sys.body_mass[self._root] - self._nominal_base_mass)[None],
          self.sys.body_ipos[self._root] - self._nominal_base_ipos]))
    if p.height_samples:
      parts.append(self._height_scan(data))
    return jp.clip(jp.concatenate(parts), -cfg.obs_clip, cfg.obs_clip)

  def _height_scan(self, data: mjx.Data) -> jax.Array:
    """Base height above the terrain at the scan points (base yaw frame), minus the
    target height, clipped to +-1 m: 0 on flat ground at the nominal height."""
    rot = data.xmat[self._root]
    yaw = jp.arctan2(rot[1, 0], rot[0, 0])
    c, s = jp.cos(yaw), jp.sin(yaw)
    pts = self._scan @ jp.array([[c, s], [-s, c]]) + data.xpos[self._root][:2]
    rel = data.xpos[self._root][2] - self._terrain_height(pts)
    return jp.clip(rel - self._cfg.reward.base_height_target, -1.0, 1.0)

  def _observe(self, data, info, last_proprio, noise_key) -> dict[str, jax.Array]:
    cfg = self._cfg
    q = self._measure(data)
    frame = self._frame(q, info["command"], info["last_action"], noise_key)
    history = last_proprio[:self._frame_size * (cfg.history_length - 1)]
    parts = [frame, history]
    if cfg.gait_obs:
      parts.append(self._gait(info["command"], info["gait_phase"]))
    state = jp.clip(jp.concatenate(parts), -cfg.obs_clip, cfg.obs_clip)
    return {"state": state, "privileged_state": self._privileged(data, q, info)}

  def _initial_obs(self, data, command, noise_key) -> dict[str, jax.Array]:
    """History filled with the first frame (LimX's deploy convention)."""
    cfg = self._cfg
    info = self._episode_info(jp.zeros(2, jp.uint32), command)
    q = self._measure(data)
    frame = self._frame(q, command, info["last_action"], noise_key)
    parts = [jp.tile(frame, cfg.history_length)]
    if cfg.gait_obs:
      parts.append(self._gait(command, info["gait_phase"]))
    state = jp.clip(jp.concatenate(parts), -cfg.obs_clip, cfg.obs_clip)
    return {"state": state, "privileged_state": self._privileged(data, q, info)}


register("LimX-Oli-31dof-Velocity", VelocityEnv, oli_flat_config)
register("LimX-Oli-31dof-Velocity-Rough", VelocityEnv, oli_rough_config)
register("Unitree-G1-29dof-Velocity", VelocityEnv, g1_flat_config)
