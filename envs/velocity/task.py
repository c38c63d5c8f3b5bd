"""The velocity-tracking task on the humanoid base (envs/humanoid.py): commands, the gait
clock, observations, the reward table and the terrain curriculum of
LimX-Oli-31dof-Velocity (flat), LimX-Oli-31dof-Velocity-Rough (heightfield) and
Unitree-G1-29dof-Velocity. One task class, parametrised by the robot's RobotSpec and a
ConfigDict (envs/velocity/config.py).

Conventions (documented decisions):
- Rewards follow the paper's table (`_reward_terms`, weights in `reward.scales`),
  weighted by ctrl_dt (the base's `_weigh`; the paper's weights follow the legged_gym /
  Isaac Lab convention). Action smoothness uses the second difference
  a_t - 2a_{t-1} + a_{t-2}. Three terms beyond the table weigh 0 by default:
  `termination` (a fall cost), `feet_phase` (feet lift to the observed gait clock) and
  `feet_contact_phase` (feet touch the ground when the clock says stance), both scored at
  the clock's phase after the step; the left foot at the phase, the right one
  `gait.offset` later.
- At an episode's first step (AutoResetWrapper restores pipeline_state and obs only) the
  env restarts its own info (last actions, command timer, gait phase) and takes the
  command from the restored observation, i.e. the command the policy saw at reset. With
  `command.resample_at_reset` a new command follows from the episode's second step;
  without it the restored one lasts `command.resample_time`.
- Terrain curriculum (`terrain.curriculum`, on for the rough task): info keeps each
  env's level and type across episodes (AutoResetWrapper leaves info alone), and the
  first step of an episode moves the restored spawn state onto the tile of the level
  that the last episode earned.
- Observation noise is uniform, in physical units, applied before the observation scales,
  to the proprioceptive state only; the privileged state is noise-free but uses the same
  scales, so its proprioceptive part equals the noise-free proprio frame (PvP's o in s).
"""

from __future__ import annotations

import jax
import jax.numpy as jp
import ml_collections
import mujoco
import numpy as np
from brax.envs import base as brax_base
from mujoco import mjx

from envs import rewards, terrain
from envs.humanoid import HumanoidEnv
from envs.layout import ObsLayout
from envs.velocity.config import joint_pattern_matches, validate_config
from robots.common import RobotSpec

FRAME_TERMS = ("base_ang_vel", "projected_gravity", "velocity_commands", "joint_pos",
               "joint_vel", "actions")
GAIT_SIZE = 5
MASS_OFFSETS_SIZE = 4  # base mass offset (kg) + base CoM offset (m, 3)
FEET_PHASE_MIN_COMMAND = 0.01  # |command| above which a motion is commanded
METRIC_KPIS = ("kpi/lin_vel_error", "kpi/ang_vel_error", "kpi/base_speed", "kpi/command_speed")
METRIC_TERRAIN_LEVEL = "curriculum/terrain_level"
# folded into the step's key for the curriculum's draw: the other draws stay as they are
CURRICULUM_RNG_STREAM = 0x7E11


def _uniform(key: jax.Array, shape, bounds) -> jax.Array:
  return jax.random.uniform(key, shape, minval=bounds[0], maxval=bounds[1])


class VelocityEnv(HumanoidEnv):
  """Velocity tracking for one robot; see the module docstring for conventions."""

  # -------------------------------------------------------------- construction

  def _validate(self, cfg: ml_collections.ConfigDict, spec: RobotSpec,
                has_velocity_limits: bool) -> None:
    validate_config(cfg, spec, has_velocity_limits)

  def _setup_task(self, m: mujoco.MjModel) -> None:
    cfg, r = self._cfg, self._cfg.reward
    self._soft_lower, self._soft_upper, self._soft_vel_limit = self._soft_joint_limits(
        r.soft_joint_pos_limit_factor, r.soft_joint_vel_limit_factor, r.joint_vel_limit)
    patterns = tuple(r.joint_deviation_joints)
    self._deviation_mask = jp.asarray(
        joint_pattern_matches(patterns, self._spec.joint_names).any(axis=0) if patterns
        else np.ones(len(self._spec.joint_names)), dtype=jp.float32)
    self._resample_steps = int(round(cfg.command.resample_time / cfg.ctrl_dt))
    self._curriculum = bool(cfg.terrain.enabled and cfg.terrain.curriculum)
    if self._terrain is not None:
      self._scan = jp.asarray(terrain.scan_points(cfg.terrain), dtype=jp.float32)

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

  @property
  def metric_names(self) -> tuple[str, ...]:
    curriculum = (METRIC_TERRAIN_LEVEL,) if self._curriculum else ()
    return (tuple(f"reward/{t}" for t in rewards.REWARD_TERMS) + METRIC_KPIS
            + super().metric_names + curriculum)

  # -------------------------------------------------------------- episode

  def reset(self, rng: jax.Array) -> brax_base.State:
    rng, k_cmd, k_yaw, k_q, k_tile, k_push, k_noise = jax.random.split(rng, 7)
    tile = self._sample_spawn_tile(k_tile)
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
    data, action = self._act(data0, action, info, k_push)

    command = info["command"]
    q = self._measure(data)
    fall = self._fell(q)
    # The gait clock advances with the physics, so the feet are rewarded against the
    # phase of the state they reached (the phase the next observation shows).
    info["gait_phase"] = jp.mod(info["gait_phase"] + self._gait_frequency(command)
                                * cfg.ctrl_dt, 1.0)
    weighted = self._weigh(self._reward_terms(
        q, data0.qvel[self._qvel_idx], command, action, info["last_action"],
        info["last_last_action"], fall, info["gait_phase"]))
    reward = sum(weighted.values())
    finite = self._finite(data)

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
    metrics.update(self._termination_metrics(data, fall, finite))
    if self._curriculum:
      metrics[METRIC_TERRAIN_LEVEL] = info["terrain_level"].astype(jp.float32)

    # The fresh episode that replaces a non-finite state; its stand pose's episode
    # counts as neither walked nor failed for the curriculum.
    fresh_cmd = self.sample_command(k_reset_cmd)
    fresh = self._episode_info(rng, fresh_cmd)
    if self._curriculum:
      fresh.update(walked=jp.zeros(()), commanded_distance=jp.zeros(()))
    fresh_obs = self._initial_obs(self._template, fresh_cmd, k_reset_noise)
    return self._finish_step(state, data, obs, reward, fall, finite, metrics, info,
                             fresh_obs, fresh, kept_metrics=(METRIC_TERRAIN_LEVEL,))

  def _episode_info(self, rng: jax.Array, command: jax.Array) -> dict[str, jax.Array]:
    zeros = jp.zeros(self._nu)
    return dict(rng=rng, command=command, last_action=zeros, last_last_action=zeros,
                command_steps_left=jp.asarray(self._resample_steps, jp.int32),
                gait_phase=jp.zeros(()))

  def _restart_info_if_first(self, info, obs, data) -> dict[str, jax.Array]:
    """At an episode's first step restart its info; the command is the one in the
    (restored) observation."""
    first = self._is_first_step(data)
    cmd = (obs["privileged_state"][self._layouts["privileged_state"].slice("velocity_commands")]
           / self._cfg.obs_scales.velocity_commands)
    restarted = self._episode_info(info["rng"], cmd)
    if self._cfg.command.resample_at_reset:  # the timer runs out at this first step
      restarted["command_steps_left"] = jp.ones((), jp.int32)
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

  # -------------------------------------------------------------- command, gait clock

  def sample_command(self, key: jax.Array) -> jax.Array:
    c = self._cfg.command
    kx, ky, kz, ks = jax.random.split(key, 4)
    cmd = jp.array([_uniform(kx, (), c.lin_vel_x), _uniform(ky, (), c.lin_vel_y),
                    _uniform(kz, (), c.ang_vel_yaw)])
    standing = jax.random.uniform(ks) < c.standing_fraction
    return jp.where(standing, jp.zeros(3), cmd)

  def _gait_frequency(self, command: jax.Array) -> jax.Array:
    g = self._cfg.gait
    return g.base_frequency + g.frequency_per_vx * jp.abs(command[0])

  def _gait(self, command: jax.Array, phase: jax.Array) -> jax.Array:
    g = self._cfg.gait
    angle = 2 * jp.pi * phase
    return jp.stack([self._gait_frequency(command), jp.asarray(g.offset, jp.float32),
                     jp.asarray(g.height, jp.float32), jp.sin(angle), jp.cos(angle)])

  # -------------------------------------------------------------- reward table

  def _reward_terms(self, q, last_qvel, command, action, last_action,
                    last_last_action, fall, gait_phase) -> dict[str, jax.Array]:
    r, g = self._cfg.reward, self._cfg.gait
    feet_gait_phase = jp.mod(gait_phase + jp.array([0.0, g.offset]), 1.0)
    commanded = jp.linalg.norm(command) > FEET_PHASE_MIN_COMMAND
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
                                      r.feet_phase_sigma, commanded),
        feet_contact_phase=rewards.feet_contact_phase(q["feet_contact"], feet_gait_phase,
                                                      commanded),
    )

  # -------------------------------------------------------------- observations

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
      parts.append(q["feet_contact"].astype(jp.float32))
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
