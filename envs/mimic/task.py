"""Motion imitation on the humanoid base (envs/humanoid.py): LimX-Oli-31dof-Mimic and
Unitree-G1-29dof-Mimic. The robot tracks reference clips (envs/mimic/reference.py);
observations, the reward table and the KPIs follow the paper's mimic tables.

Conventions (documented decisions):
- The reference a state is compared with is the clip's frame at that state's time; the
  policy sees the reference of its current state (BeyondMimic's convention). Its
  mimic-reference term (`reference`, 2 J + 7) is the reference joint positions (minus
  the default pose, scaled like joint_pos) and velocities (scaled like joint_vel), the
  reference root orientation in the robot's root frame (6D: the first two columns of
  the relative rotation) and the reference root height.
- Reference-state initialisation: an episode starts at a clip and frame drawn by
  adaptive sampling (`start`), in the reference's pose and velocity, turned about the
  world z axis by a random heading (`reset.yaw_range`; the whole reference turns with
  it). Each env keeps its own failure histogram over the start bins (the envs of a
  batch are independent); it decays at every episode end and counts a failure at the
  bin where the episode terminated.
- At an episode's first step (Brax's AutoResetWrapper restores the state of the env's
  first reset) the env draws the episode's start and moves the restored state there;
  the action of that one step was chosen on the restored observation.
- The clip's end is a time-out, not a termination: the env pushes Brax's EpisodeWrapper
  step counter past any episode length, so the episode is truncated and bootstrapped.
- Terminations: the velocity task's fall (base height, tilt) and BeyondMimic's tracking
  ones: root height or a hand's or foot's height off the reference's by more than
  `termination.anchor_height` / `end_effector_height`, or the gravity direction in the
  root frame off by more than `termination.anchor_orientation` (its z component).
- The paper's privileged state lists velocity_commands; the mimic task has no command,
  so it is left out. PvP's privileged part is `base_lin_vel` and `base_orientation`.
"""

from __future__ import annotations

import jax
import jax.numpy as jp
import ml_collections
import mujoco
import numpy as np
from brax import math as bmath
from brax.envs import base as brax_base
from mujoco import mjx

from envs import rewards
from envs.humanoid import HumanoidEnv, yaw_quat
from envs.layout import ObsLayout
from envs.mimic.config import validate_config
from envs.mimic.reference import Bins, build_reference, load_clips
from envs.motions import MotionError, kinematics
from pvp_jax.config import ConfigError
from robots.common import RobotSpec

PROPRIO_TERMS = ("base_ang_vel", "projected_gravity", "joint_pos", "joint_vel", "actions",
                 "reference")
METRIC_KPIS = ("kpi/joint_pos_error", "kpi/keypoint_error", "kpi/keypoint_error_local",
               "kpi/feet_distance_error", "kpi/clip_completed")
METRIC_TRACKING = "termination/tracking"
END_EFFECTORS = ("left_hand", "right_hand", "left_foot", "right_foot")
TIME_OUT_STEPS = 2**30   # EpisodeWrapper's counter at a clip's end: past any length


def _rot6d(rot: jax.Array) -> jax.Array:
  """The first two columns of a rotation matrix, flattened row by row."""
  return rot[:, :2].reshape(-1)


class MimicEnv(HumanoidEnv):
  """Motion imitation for one robot; see the module docstring for conventions."""

  # -------------------------------------------------------------- construction

  def _validate(self, cfg: ml_collections.ConfigDict, spec: RobotSpec,
                has_velocity_limits: bool) -> None:
    validate_config(cfg, tuple(spec.joint_names), has_velocity_limits)

  def _setup_task(self, m: mujoco.MjModel) -> None:
    cfg, r = self._cfg, self._cfg.reward
    try:
      clips = load_clips(cfg.motions, cfg.robot, cfg.ctrl_dt)
    except MotionError as e:
      raise ConfigError(f"config key 'motions' got {cfg.motions!r}: {e}") from None
    self.clip_names = tuple(c.name for c in clips)
    keypoints = kinematics(cfg.robot).keypoint_bodies
    self.keypoint_names = tuple(keypoints)
    self._ref = build_reference(clips, tuple(keypoints.values()))
    self._keypoint_bodies = jp.asarray([m.body(b).id for b in keypoints.values()])
    self._end_effectors = jp.asarray([self.keypoint_names.index(k) for k in END_EFFECTORS])
    self._feet_keypoints = (self.keypoint_names.index("left_foot"),
                            self.keypoint_names.index("right_foot"))
    self._bins = Bins.of([c.num_frames for c in clips],
                         max(1, int(round(cfg.start.bin_s / cfg.ctrl_dt))))
    names = list(self._spec.joint_names)
    self._waist = jp.asarray([names.index(j) for j in r.waist_joints])
    self._soft_lower, self._soft_upper, self._soft_vel_limit = self._soft_joint_limits(
        r.soft_joint_pos_limit_factor, r.soft_joint_vel_limit_factor, r.joint_vel_limit)
    self._soft_torque_limit = jp.asarray(
        np.asarray(self._spec.torque_limit) * r.soft_torque_limit_factor, jp.float32)
    self._nominal_body_mass = jp.asarray(m.body_mass[1:], jp.float32)

  def _make_layouts(self) -> dict[str, ObsLayout]:
    n = self._nu
    reference = ("reference", 2 * n + 7)
    proprio = [("base_ang_vel", 3), ("projected_gravity", 3), ("joint_pos", n),
               ("joint_vel", n), ("actions", n), reference]
    privileged = [("base_lin_vel", 3), ("base_ang_vel", 3), ("base_pos_z", 1),
                  ("mass_offsets", self._mj_model.nbody - 1), ("base_orientation", 6),
                  ("projected_gravity", 3), ("joint_pos", n), ("joint_vel", n),
                  ("actions", n), ("previous_actions", n), reference]
    return {"state": ObsLayout.of(proprio), "privileged_state": ObsLayout.of(privileged)}

  @property
  def metric_names(self) -> tuple[str, ...]:
    return (tuple(f"reward/{t}" for t in self._cfg.reward.scales) + METRIC_KPIS
            + (METRIC_TRACKING,) + super().metric_names)

  @property
  def num_clips(self) -> int:
    return len(self.clip_names)

  @property
  def clip_lengths(self) -> tuple[int, ...]:
    """Frames of each clip at the control rate."""
    return tuple(int(n) for n in np.asarray(self._ref.lengths))

  # -------------------------------------------------------------- reference

  def reference(self, info: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """The episode's reference at its current frame, turned by its heading."""
    ref = self._ref.at(info["clip"], info["frame"])
    turn = yaw_quat(info["yaw"])
    spin = lambda v: bmath.rotate(v, turn)
    return dict(joint_pos=ref["joint_pos"], joint_vel=ref["joint_vel"],
                root_pos=spin(ref["root_pos"]),
                root_quat=bmath.quat_mul(turn, ref["root_quat"]),
                root_lin_vel=spin(ref["root_lin_vel"]),
                root_ang_vel=spin(ref["root_ang_vel"]),
                keypoints=jax.vmap(spin)(ref["keypoints"]))

  def _start_state(self, data: mjx.Data, info, key: jax.Array) -> mjx.Data:
    """`data` moved to the reference of `info`'s clip and frame: pose and velocities
    (the root's angular velocity in its own frame, as MuJoCo's free joint keeps it)."""
    ref = self.reference(info)
    noise = jax.random.uniform(key, (self._nu,), minval=-1.0, maxval=1.0)
    qpos = (data.qpos.at[0:3].set(ref["root_pos"]).at[3:7].set(ref["root_quat"])
            .at[self._qpos_idx].set(ref["joint_pos"] + self._cfg.reset.joint_pos_noise * noise))
    qvel = (data.qvel.at[0:3].set(ref["root_lin_vel"])
            .at[3:6].set(bmath.inv_rotate(ref["root_ang_vel"], ref["root_quat"]))
            .at[self._qvel_idx].set(ref["joint_vel"]))
    return data.replace(qpos=qpos, qvel=qvel, ctrl=self.ctrl_from_action(jp.zeros(self._nu)))

  def _draw_start(self, key: jax.Array, failures: jax.Array,
                  assigned_clip: jax.Array) -> dict[str, jax.Array]:
    """An episode's clip, frame and heading; an env with an `assigned_clip` (>= 0, set by
    the evaluator) plays that clip from its first frame."""
    s = self._cfg.start
    k_start, k_yaw = jax.random.split(key)
    uniform = s.uniform_fraction if s.adaptive else 1.0
    clip, frame = self._bins.sample(k_start, failures, uniform, tuple(s.kernel))
    assigned = assigned_clip >= 0
    clip, frame = jp.where(assigned, assigned_clip, clip), jp.where(assigned, 0, frame)
    yaw_range = self._cfg.reset.yaw_range
    yaw = jax.random.uniform(k_yaw, (), minval=-yaw_range, maxval=yaw_range)
    return dict(clip=clip, frame=frame, yaw=yaw, last_action=jp.zeros(self._nu),
                last_last_action=jp.zeros(self._nu))

  # -------------------------------------------------------------- episode

  def reset(self, rng: jax.Array) -> brax_base.State:
    rng, k_start, k_q, k_push, k_noise = jax.random.split(rng, 5)
    failures = jp.zeros(self._bins.count)
    assigned = jp.asarray(-1, jp.int32)
    info = dict(rng=rng, failures=failures, assigned_clip=assigned,
                push_steps_left=self._sample_push_steps(k_push),
                **self._draw_start(k_start, failures, assigned))
    data = mjx.kinematics(self.sys, self._start_state(
        self._template.replace(time=jp.zeros(())), info, k_q))
    obs = self._observe(data, info, k_noise)
    metrics = {k: jp.zeros(()) for k in self.metric_names}
    return brax_base.State(data, obs, jp.zeros(()), jp.zeros(()), metrics, info)

  def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
    cfg = self._cfg
    info = dict(state.info)
    rng, k_start, k_q, k_push, k_noise, k_fresh = jax.random.split(info["rng"], 6)
    data0 = state.pipeline_state
    first = self._is_first_step(data0)
    drawn = self._draw_start(k_start, info["failures"], info["assigned_clip"])
    for k, v in drawn.items():
      info[k] = jp.where(first, v, info[k])
    start = self._start_state(data0, info, k_q)   # moves qpos, qvel and ctrl only
    data0 = data0.replace(**{k: jp.where(first, getattr(start, k), getattr(data0, k))
                             for k in ("qpos", "qvel", "ctrl")})
    data, action = self._act(data0, action, info, k_push)

    info["frame"] = info["frame"] + 1
    ref = self.reference(info)
    q = self._measure(data)
    keypoints = data.xpos[self._keypoint_bodies]
    tracking_lost = self._tracking_lost(data, q, keypoints, ref)
    fall = self._fell(q) | tracking_lost
    finite = self._finite(data)
    clip_end = info["frame"] >= self._ref.lengths[info["clip"]] - 1
    weighted = self._weigh(self._reward_terms(q, data0.qvel[self._qvel_idx], data.qpos[3:7],
                                              keypoints, ref, action, info["last_action"]))
    reward = sum(weighted.values())

    ended = fall | clip_end
    bin_hit = jax.nn.one_hot(self._bins.bin_of(info["clip"], info["frame"]), self._bins.count)
    d = cfg.start.failure_decay
    info["failures"] = jp.where(ended & finite, (1 - d) * info["failures"]
                                + d * jp.where(fall, bin_hit, 0.0), info["failures"])
    if "steps" in info:   # under Brax's EpisodeWrapper: the clip's end is a time-out
      info["steps"] = jp.where(clip_end & ~fall, TIME_OUT_STEPS, info["steps"])
    info["last_last_action"] = info["last_action"]
    info["last_action"] = action
    info["rng"] = rng
    obs = self._observe(data, info, k_noise)

    metrics = {f"reward/{k}": v for k, v in weighted.items()}
    metrics.update(self._kpis(q, keypoints, ref))
    metrics["kpi/clip_completed"] = (clip_end & ~fall).astype(jp.float32)
    metrics.update(self._termination_metrics(data, fall, finite))
    metrics[METRIC_TRACKING] = (tracking_lost & finite).astype(jp.float32)

    fresh = self._draw_start(k_fresh, info["failures"], info["assigned_clip"])
    fresh_obs = self._observe(self._template, {**info, **fresh}, None)
    return self._finish_step(state, data, obs, reward, fall, finite, metrics, info,
                             fresh_obs, fresh)

  def _tracking_lost(self, data, q, keypoints, ref) -> jax.Array:
    """BeyondMimic's terminations: root height, root orientation (gravity's z in the
    root frame), hands' and feet's heights away from the reference's."""
    t = self._cfg.termination
    root_rot = data.xmat[self._root]
    ref_rot = bmath.quat_to_3x3(ref["root_quat"])
    gravity_z = lambda rot: -rot[2, 2]   # z of R^T (0, 0, -1)
    ee = self._end_effectors
    return ((jp.abs(data.xpos[self._root, 2] - ref["root_pos"][2]) > t.anchor_height)
            | (jp.abs(gravity_z(root_rot) - gravity_z(ref_rot)) > t.anchor_orientation)
            | jp.any(jp.abs(keypoints[ee, 2] - ref["keypoints"][ee, 2]) > t.end_effector_height))

  # -------------------------------------------------------------- reward table, KPIs

  def _feet_distance(self, keypoints: jax.Array) -> jax.Array:
    left, right = self._feet_keypoints
    return jp.linalg.norm(keypoints[left] - keypoints[right])

  def _reward_terms(self, q, last_qvel, root_quat, keypoints, ref, action, last_action
                    ) -> dict[str, jax.Array]:
    r = self._cfg.reward
    root_pos = self._keypoint_root(keypoints)
    ref_root_pos = self._keypoint_root(ref["keypoints"])
    return dict(
        joint_pos_tracking=rewards.joint_pos_tracking(q["joint_pos"], ref["joint_pos"],
                                                      r.joint_pos_tracking_sigma),
        feet_distance_tracking=rewards.feet_distance_tracking(
            self._feet_distance(keypoints), self._feet_distance(ref["keypoints"]),
            r.feet_distance_sigma),
        waist_tracking=rewards.waist_tracking(q["joint_pos"][self._waist],
                                              ref["joint_pos"][self._waist]),
        action_rate=rewards.action_rate(action, last_action),
        joint_vel=rewards.joint_vel(q["joint_vel"]),
        joint_acc=rewards.joint_acc(q["joint_vel"], last_qvel, self._cfg.ctrl_dt),
        joint_torque=rewards.joint_torque(q["torque"]),
        joint_pos_limits=rewards.joint_pos_limits(q["joint_pos"], self._soft_lower,
                                                  self._soft_upper),
        joint_torque_limits=rewards.joint_torque_limits(q["torque"], self._soft_torque_limit),
        joint_vel_limits=rewards.joint_vel_limits(q["joint_vel"], self._soft_vel_limit),
        anchor_pos_tracking=rewards.anchor_pos_tracking(root_pos, ref_root_pos,
                                                        r.anchor_pos_sigma),
        anchor_ori_tracking=rewards.anchor_ori_tracking(root_quat, ref["root_quat"],
                                                        r.anchor_ori_sigma),
        body_pos_tracking=rewards.body_pos_tracking(keypoints, ref["keypoints"], root_pos,
                                                    root_quat, ref_root_pos, ref["root_quat"],
                                                    r.body_pos_sigma),
    )

  def _kpis(self, q, keypoints, ref) -> dict[str, jax.Array]:
    """Tracking errors of the field: joint positions (mean |error|, rad), keypoints in
    the world and relative to the root (mean distance, m), the feet's distance (m)."""
    root = self._keypoint_root(keypoints)
    ref_root = self._keypoint_root(ref["keypoints"])
    return {
        "kpi/joint_pos_error": jp.mean(jp.abs(q["joint_pos"] - ref["joint_pos"])),
        "kpi/keypoint_error": jp.mean(jp.linalg.norm(keypoints - ref["keypoints"], axis=-1)),
        "kpi/keypoint_error_local": jp.mean(jp.linalg.norm(
            (keypoints - root) - (ref["keypoints"] - ref_root), axis=-1)),
        "kpi/feet_distance_error": jp.abs(self._feet_distance(keypoints)
                                          - self._feet_distance(ref["keypoints"])),
    }

  def _keypoint_root(self, keypoints: jax.Array) -> jax.Array:
    return keypoints[self.keypoint_names.index("pelvis")]

  # -------------------------------------------------------------- observations

  def _reference_term(self, data: mjx.Data, info) -> jax.Array:
    s = self._cfg.obs_scales
    ref = self.reference(info)
    relative = data.xmat[self._root].T @ bmath.quat_to_3x3(ref["root_quat"])
    return jp.concatenate([(ref["joint_pos"] - self._default_q) * s.joint_pos,
                           ref["joint_vel"] * s.joint_vel, _rot6d(relative),
                           ref["root_pos"][2:3]])

  def _observe(self, data: mjx.Data, info, noise_key) -> dict[str, jax.Array]:
    """Proprioceptive state (noisy when `noise_key` is given) and privileged state
    (noise-free, same scales: its proprioceptive terms equal the noise-free state's)."""
    cfg = self._cfg
    s, nz = cfg.obs_scales, cfg.noise
    q = self._measure(data)
    ang, grav = q["gyro"], q["projected_gravity"]
    jpos, jvel = q["joint_pos"] - self._default_q, q["joint_vel"]
    reference = self._reference_term(data, info)
    clean = dict(base_ang_vel=ang * s.base_ang_vel, projected_gravity=grav * s.projected_gravity,
                 joint_pos=jpos * s.joint_pos, joint_vel=jvel * s.joint_vel,
                 actions=info["last_action"], reference=reference)
    noisy = dict(clean)
    if noise_key is not None and nz.enabled:
      keys = jax.random.split(noise_key, 4)
      u = lambda k, x, a: x + a * jax.random.uniform(k, x.shape, minval=-1.0, maxval=1.0)
      noisy.update(base_ang_vel=u(keys[0], ang, nz.base_ang_vel) * s.base_ang_vel,
                   projected_gravity=u(keys[1], grav, nz.projected_gravity) * s.projected_gravity,
                   joint_pos=u(keys[2], jpos, nz.joint_pos) * s.joint_pos,
                   joint_vel=u(keys[3], jvel, nz.joint_vel) * s.joint_vel)
    privileged = dict(
        clean, base_lin_vel=q["lin_vel"] * s.base_lin_vel, base_pos_z=q["base_height"][None],
        mass_offsets=self.sys.body_mass[1:] - self._nominal_body_mass,
        base_orientation=_rot6d(data.xmat[self._root]),
        previous_actions=info["last_last_action"])
    pack = lambda layout, parts: jp.clip(
        jp.concatenate([parts[name] for name in self._layouts[layout].names]),
        -cfg.obs_clip, cfg.obs_clip)
    return {"state": pack("state", noisy), "privileged_state": pack("privileged_state", privileged)}
