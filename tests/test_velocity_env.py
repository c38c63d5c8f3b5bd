"""Velocity-tracking tasks (envs/velocity/ on envs/humanoid.py and envs/physics.py) on CPU
with a few envs.

Compiles are shared: one module fixture runs Brax's full training stack
(DomainRandomizationVmapWrapper + EpisodeWrapper + AutoResetWrapper) on Oli flat; the
rough and G1 tasks each compile one jit(vmap(step))."""

from __future__ import annotations

import ctypes
import functools
import math
import re
import types

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest
from brax.envs.wrappers import training

import envs
from envs import physics, rewards, velocity
from pvp_jax.training import physics_impl

OLI = "LimX-Oli-31dof-Velocity"
ROUGH = "LimX-Oli-31dof-Velocity-Rough"
G1 = "Unitree-G1-29dof-Velocity"
NUM_ENVS = 4
EPISODE_LENGTH = 60        # steps: 0.6 s at 100 Hz, so the 0.5 s comparison fits in
COMPARE_STEPS = 50         # 0.5 s of zero actions
PRIVILEGED_EXTRAS = dict(feet_contact=True, friction=True, mass_offsets=True)


def _frames(obs_state, layout, term, history):
  return [np.asarray(obs_state[..., layout.slice(f"{term}@{k}")]) for k in range(history)]


@pytest.fixture(scope="module")
def oli():
  # the gait terms weighted (0 by default) so that the reference test checks them
  env = envs.make(OLI, privileged=PRIVILEGED_EXTRAS,
                  reward=dict(scales=dict(feet_phase=1.0, feet_contact_phase=0.5)))
  keys = jax.random.split(jax.random.PRNGKey(7), NUM_ENVS)
  wrapped = training.wrap(env, episode_length=EPISODE_LENGTH,
                          randomization_fn=functools.partial(env.randomization_fn, rng=keys))
  reset = jax.jit(wrapped.reset)
  step = jax.jit(wrapped.step)
  state0 = reset(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
  zeros = jp.zeros((NUM_ENVS, env.action_size))
  states = [state0]
  for _ in range(EPISODE_LENGTH + 2):
    states.append(step(states[-1], zeros))
  return types.SimpleNamespace(env=env, wrapped=wrapped, reset=reset, step=step,
                               states=states, zeros=zeros)


# ------------------------------------------------------------------ config, layout

def test_registry_has_the_three_tasks():
  assert {OLI, ROUGH, G1} <= set(envs.registered())


@pytest.mark.parametrize("overrides, match", [
    (dict(ctrl_dt=0.003), "ctrl_dt"),
    (dict(command=dict(standing_fraction=1.5)), "command.standing_fraction"),
    (dict(command=dict(lin_vel_x=(1.0, -1.0))), "command.lin_vel_x"),
    (dict(reward=dict(scales=dict(base_height=0.5))), "reward.scales.base_height"),
    (dict(reward=dict(scales=dict(feet_phase=-1.0))), "reward.scales.feet_phase"),
    (dict(reward=dict(feet_phase_sigma=0.0)), "reward.feet_phase_sigma"),
    (dict(reward=dict(joint_deviation_joints=("no_such_joint",))),
     "reward.joint_deviation_joints"),
    (dict(reward=dict(joint_deviation_joints=("waist_(yaw",))),
     "reward.joint_deviation_joints"),
    (dict(termination=dict(max_tilt=4.0)), "termination.max_tilt"),
    (dict(privileged=dict(height_samples=True)), "privileged.height_samples"),
    (dict(terrain=dict(curriculum=True)), "terrain.curriculum"),
    (dict(domain_randomization=dict(kp_scale=(0.0, 1.0))), "domain_randomization.kp_scale"),
    (dict(physics=dict(iterations=0)), "physics.iterations"),
    (dict(physics=dict(matmul_precision="fp64")), "physics.matmul_precision"),
    (dict(physics=dict(warp_contacts_per_env=1)), "physics.warp_contacts_per_env"),
    (dict(physics=dict(warp_constraints_per_env=0)), "physics.warp_constraints_per_env"),
])
def test_out_of_range_values_fail_naming_the_key(overrides, match):
  with pytest.raises(ValueError, match=match.replace(".", r"\.")):
    envs.make(OLI, **overrides)


def test_unknown_key_fails_naming_it():
  with pytest.raises(KeyError, match=r"reward\.scales\.feet_air_time"):
    envs.make(OLI, reward=dict(scales=dict(feet_air_time=1.0)))


def test_observation_layout_oli():
  env = envs.make(OLI)
  state, priv = env.obs_layout["state"], env.obs_layout["privileged_state"]
  frame = ["base_ang_vel", "projected_gravity", "velocity_commands", "joint_pos",
           "joint_vel", "actions"]
  assert state.names == tuple(f"{t}@{k}" for k in range(5) for t in frame) + ("gait",)
  assert state.size == 515 and env.observation_size["state"] == (515,)
  assert [s for _, s in state.terms[:6]] == [3, 3, 3, 31, 31, 31]
  assert priv.names == ("base_lin_vel",) + tuple(frame) + ("gait",)
  assert priv.size == 110 and env.observation_size["privileged_state"] == (110,)
  assert env.action_size == 31
  no_gait = envs.make(OLI, gait_obs=False)
  assert no_gait.obs_layout["state"].size == 510   # LimX's released-policy input
  assert "gait" not in no_gait.obs_layout["state"].names


def test_observation_layout_extras_and_g1():
  env = envs.make(OLI, privileged=PRIVILEGED_EXTRAS)
  priv = env.obs_layout["privileged_state"]
  assert priv.names[-3:] == ("feet_contact", "friction", "mass_offsets")
  assert priv.size == 110 + 2 + 1 + 4
  g1 = envs.make(G1)
  assert g1.obs_layout["state"].size == 5 * (9 + 3 * 29) + 5
  assert g1.action_size == 29 and g1.n_substeps == 10 and g1.dt == 0.02
  rough = envs.make(ROUGH)
  assert rough.obs_layout["privileged_state"].names[-1] == "height_samples"
  assert rough.obs_layout["privileged_state"].size == 110 + 77


# ------------------------------------------------------------------ reward terms

def test_reward_functions_match_hand_computed_values():
  v = jp.array([0.5, 0.2, 0.1])
  w = jp.array([0.3, -0.4, 0.7])
  cmd = jp.array([0.3, -0.1, 0.4])
  sigma = 0.35
  np.testing.assert_allclose(rewards.tracking_lin_vel(v, cmd, sigma),
                             math.exp(-(0.2**2 + 0.3**2) / (2 * sigma**2)), rtol=1e-6)
  np.testing.assert_allclose(rewards.tracking_ang_vel(w, cmd, sigma),
                             math.exp(-(0.3**2) / (2 * sigma**2)), rtol=1e-6)
  np.testing.assert_allclose(rewards.base_height(jp.array(0.8), 0.9), 0.01, rtol=1e-5)
  np.testing.assert_allclose(rewards.lin_vel_z(v), 0.01, rtol=1e-5)
  np.testing.assert_allclose(rewards.ang_vel_xy(w), 0.09 + 0.16, rtol=1e-6)
  a, a1, a2 = jp.array([1.0, 0.0]), jp.array([0.5, 1.0]), jp.array([0.0, 3.0])
  # second difference: (1 - 1 + 0, 0 - 2 + 3) = (0, 1)
  np.testing.assert_allclose(rewards.action_smoothness(a, a1, a2), 1.0, rtol=1e-6)
  np.testing.assert_allclose(rewards.action_smoothness(a, a, a), 0.0, atol=1e-7)
  qd, qd0 = jp.array([1.0, -2.0]), jp.array([0.5, -2.5])
  np.testing.assert_allclose(rewards.joint_vel(qd), 5.0, rtol=1e-6)
  np.testing.assert_allclose(rewards.joint_acc(qd, qd0, 0.01), 2 * 50.0**2, rtol=1e-6)
  q, q0 = jp.array([0.3, -0.2]), jp.array([0.1, 0.1])
  np.testing.assert_allclose(rewards.joint_deviation(q, q0, jp.array([1.0, 1.0])), 0.5,
                             rtol=1e-6)
  np.testing.assert_allclose(rewards.joint_deviation(q, q0, jp.array([0.0, 1.0])), 0.3,
                             rtol=1e-6)
  tau = jp.array([-10.0, 4.0])
  np.testing.assert_allclose(rewards.joint_power(tau, qd), 10 + 8, rtol=1e-6)
  np.testing.assert_allclose(rewards.joint_torque(tau), 116.0, rtol=1e-6)
  lo, hi = jp.array([-0.1, -0.1]), jp.array([0.2, 0.2])
  np.testing.assert_allclose(rewards.joint_pos_limits(q, lo, hi), 0.1 + 0.1, rtol=1e-5)
  np.testing.assert_allclose(rewards.joint_vel_limits(qd, jp.array([0.5, 3.0])), 0.5,
                             rtol=1e-6)
  # swing over the first half of the cycle, peak at a quarter; stance over the second
  np.testing.assert_allclose(rewards.swing_height(jp.array([0.0, 0.25, 0.5, 0.75]), 0.1),
                             [0.0, 0.1, 0.0, 0.0], atol=1e-7)
  lift, phase = jp.array([0.1, 0.02]), jp.array([0.25, 0.75])
  np.testing.assert_allclose(rewards.feet_phase(lift, phase, 0.1, 0.05, jp.array(True)),
                             math.exp(-0.02**2 / (2 * 0.05**2)), rtol=1e-6)
  # left foot in swing, right in stance: both agree up and down, one or none when not
  contact_phase = lambda contact, commanded=True: float(rewards.feet_contact_phase(
      jp.array(contact), phase, jp.array(commanded)))
  assert contact_phase([False, True]) == 1.0
  assert contact_phase([True, True]) == 0.5 and contact_phase([False, False]) == 0.5
  assert contact_phase([True, False]) == 0.0
  assert contact_phase([False, True], commanded=False) == 0.0


def test_env_reward_wiring_on_constructed_state():
  """The env feeds each term the right quantities (soft limits from the model ranges,
  velocity limits of the robot, deviation mask)."""
  env = envs.make(OLI, reward=dict(joint_deviation_joints=("waist_yaw_joint",)))
  m, spec = env.mj_model, env._spec
  n = env.action_size
  ranges = np.array([m.joint(j).range for j in spec.joint_names])
  qpos = ranges[:, 1] + 0.05            # 0.05 rad beyond every hard upper limit
  half = 0.5 * (ranges[:, 1] - ranges[:, 0])
  from robots.oli import constants
  qvel = np.asarray(constants.VELOCITY_LIMIT) * 1.0   # 10% above the soft limits
  lift = 0.12 * np.sin(2 * np.pi * 0.2) + 0.03   # left foot in swing, 3 cm above its target
  q = dict(lin_vel=jp.zeros(3), ang_vel=jp.zeros(3), base_height=jp.array(0.5),
           joint_pos=jp.asarray(qpos), joint_vel=jp.asarray(qvel), torque=jp.ones(n),
           feet_lift=jp.array([lift, 0.0]), feet_contact=jp.array([True, True]))
  args = (q, jp.zeros(n), jp.array([0.5, 0.0, 0.0]), jp.zeros(n), jp.zeros(n), jp.zeros(n),
          jp.array(True), jp.array(0.2))   # the right foot at phase 0.7: stance
  terms = env._reward_terms(*args)
  assert set(terms) == set(rewards.REWARD_TERMS)
  assert float(terms["termination"]) == 1.0
  np.testing.assert_allclose(terms["joint_pos_limits"], np.sum(0.05 + 0.1 * half), rtol=1e-4)
  np.testing.assert_allclose(terms["joint_vel_limits"], np.sum(0.1 * qvel), rtol=1e-4)
  i = spec.joint_names.index("waist_yaw_joint")
  np.testing.assert_allclose(terms["joint_deviation"],
                             abs(qpos[i] - spec.default_joint_pos[i]), rtol=1e-5)
  np.testing.assert_allclose(terms["base_height"],
                             (0.5 - constants.STAND_BASE_HEIGHT)**2, rtol=1e-5)
  np.testing.assert_allclose(terms["tracking_lin_vel"], np.exp(-0.25 / (2 * 0.35**2)),
                             rtol=1e-5)
  np.testing.assert_allclose(terms["feet_phase"], np.exp(-0.03**2 / (2 * 0.07**2)), rtol=1e-5)
  assert float(terms["feet_contact_phase"]) == 0.5   # the swing foot is still down
  standing = env._reward_terms(*args[:2], jp.zeros(3), *args[3:])
  # no gait reward for a standing command
  assert float(standing["feet_phase"]) == float(standing["feet_contact_phase"]) == 0.0
  np.testing.assert_allclose(terms["joint_acc"], np.sum((qvel / 0.01)**2), rtol=1e-4)


def test_joint_deviation_joints_are_full_match_regular_expressions():
  """Isaac Lab style groups: hip roll / yaw, the waist and the arms, not the sagittal legs."""
  patterns = ("(left|right)_hip_(roll|yaw)_joint", "waist_.+",
              "(left|right)_(shoulder|elbow|wrist)_.+")
  env = envs.make(OLI, reward=dict(joint_deviation_joints=patterns))
  names = [n for n, w in zip(env._spec.joint_names, np.asarray(env._deviation_mask)) if w]
  assert len(names) == 4 + 3 + 14 and "head_yaw_joint" not in names
  assert not any(k in n for n in names for k in ("hip_pitch", "knee", "ankle"))
  # a full match: "waist_yaw" alone names no joint
  with pytest.raises(ValueError, match="'waist_yaw' matches none"):
    envs.make(OLI, reward=dict(joint_deviation_joints=("waist_yaw",)))


def _numpy_terms(env, prev, cur, action):
  """Every reward term recomputed in numpy from two consecutive (unbatched) states."""
  cfg, spec, m = env.config, env._spec, env.mj_model
  d0, d1 = prev.pipeline_state, cur.pipeline_state
  qi = np.asarray(env._qpos_idx)
  vi = np.asarray(env._qvel_idx)
  root = m.body(spec.root_body).id
  rot = np.asarray(d1.xmat[root])
  lin = rot.T @ np.asarray(d1.qvel[:3])
  ang = np.asarray(d1.qvel[3:6])
  cmd = np.asarray(prev.info["command"])
  r = cfg.reward
  qd, qd0 = np.asarray(d1.qvel[vi]), np.asarray(d0.qvel[vi])
  q = np.asarray(d1.qpos[qi])
  tau = np.asarray(d1.actuator_force)
  a1, a2 = np.asarray(prev.info["last_action"]), np.asarray(prev.info["last_last_action"])
  ranges = np.array([m.joint(j).range for j in spec.joint_names])
  mid, half = ranges.mean(1), 0.5 * (ranges[:, 1] - ranges[:, 0])
  lo, hi = mid - 0.9 * half, mid + 0.9 * half
  from robots.oli import constants
  vlim = 0.9 * np.asarray(constants.VELOCITY_LIMIT)
  feet = [m.body(b).id for b in spec.feet_bodies]
  stand = mujoco.MjData(m)
  stand.qpos[:] = m.keyframe(spec.stand_keyframe).qpos
  stand.qpos[qi] = spec.default_joint_pos
  mujoco.mj_kinematics(m, stand)
  lift = np.asarray(d1.xpos[feet, 2]) - stand.xpos[feet, 2]
  phase = (float(cur.info["gait_phase"]) + np.array([0.0, cfg.gait.offset])) % 1.0
  swing = cfg.gait.height * np.clip(np.sin(2 * np.pi * phase), 0, None)
  commanded = np.linalg.norm(cmd) > 0.01
  feet_phase = (np.exp(-np.sum((lift - swing)**2) / (2 * r.feet_phase_sigma**2))
                if commanded else 0.0)
  contact = np.array([float(np.asarray(d1.sensordata)[m.sensor_adr[m.sensor(s).id]]) > 0
                      for s in spec.foot_contact_sensors])
  feet_contact_phase = np.mean(contact == (phase >= 0.5)) if commanded else 0.0
  return dict(
      tracking_lin_vel=np.exp(-np.sum((lin[:2] - cmd[:2])**2) / (2 * r.tracking_lin_vel_sigma**2)),
      tracking_ang_vel=np.exp(-(ang[2] - cmd[2])**2 / (2 * r.tracking_ang_vel_sigma**2)),
      base_height=(float(d1.xpos[root][2]) - r.base_height_target)**2,
      lin_vel_z=lin[2]**2,
      ang_vel_xy=np.sum(ang[:2]**2),
      action_smoothness=np.sum((action - 2 * a1 + a2)**2),
      joint_vel=np.sum(qd**2),
      joint_acc=np.sum(((qd - qd0) / cfg.ctrl_dt)**2),
      joint_deviation=np.sum(np.abs(q - spec.default_joint_pos)),
      joint_power=np.sum(np.abs(tau) * np.abs(qd)),
      joint_torque=np.sum(tau**2),
      joint_pos_limits=np.sum(np.clip(lo - q, 0, None) + np.clip(q - hi, 0, None)),
      joint_vel_limits=np.sum(np.clip(np.abs(qd) - vlim, 0, None)),
      termination=float(float(d1.xpos[root][2]) < cfg.termination.min_base_height
                        or -rot[2, 2] > -np.cos(cfg.termination.max_tilt)),
      feet_phase=feet_phase,
      feet_contact_phase=feet_contact_phase,
  )


def test_weights_applied_exactly_once(oli):
  env, cfg = oli.env, oli.env.config
  rng = np.random.default_rng(0)
  prev = oli.states[3]
  actions = [rng.uniform(-1, 1, (NUM_ENVS, env.action_size)).astype(np.float32)
             for _ in range(3)]
  for a in actions:   # three steps, so a_{t-1} and a_{t-2} are non-zero
    cur = oli.step(prev, jp.asarray(a))
    last_prev, prev = prev, cur
  a = actions[-1]
  for i in range(NUM_ENVS):
    p = jax.tree_util.tree_map(lambda x: x[i], last_prev)
    c = jax.tree_util.tree_map(lambda x: x[i], cur)
    expected = _numpy_terms(env, p, c, a[i])
    total = 0.0
    for term in rewards.REWARD_TERMS:
      want = cfg.reward.scales[term] * expected[term] * cfg.ctrl_dt
      got = float(c.metrics[f"reward/{term}"])
      np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-9, err_msg=term)
      total += got
    np.testing.assert_allclose(float(c.reward), total, rtol=1e-5, atol=1e-7)
    assert abs(float(c.metrics["reward/action_smoothness"])) > 0
  assert np.any(np.asarray(cur.metrics["reward/feet_phase"]) > 0)
  assert np.any(np.asarray(cur.metrics["reward/feet_contact_phase"]) > 0)


# ------------------------------------------------------------------ observations

def test_history_filled_at_reset_and_shifts_newest_first(oli):
  layout = oli.env.obs_layout["state"]
  s0, s1, s2 = oli.states[0], oli.states[1], oli.states[2]
  for term in velocity.FRAME_TERMS:
    f0 = _frames(s0.obs["state"], layout, term, 5)
    for k in range(1, 5):
      np.testing.assert_array_equal(f0[k], f0[0])
    f1 = _frames(s1.obs["state"], layout, term, 5)
    f2 = _frames(s2.obs["state"], layout, term, 5)
    for k in range(1, 5):
      np.testing.assert_array_equal(f1[k], f0[k - 1])
      np.testing.assert_array_equal(f2[k], f1[k - 1])
  # noise makes consecutive joint-velocity frames differ
  assert not np.array_equal(_frames(s2.obs["state"], layout, "joint_vel", 1)[0],
                            _frames(s1.obs["state"], layout, "joint_vel", 1)[0])


def test_observation_scales_and_noise_bounds(oli):
  env, cfg = oli.env, oli.env.config
  sl, pl = env.obs_layout["state"], env.obs_layout["privileged_state"]
  s = oli.states[5]
  d = s.pipeline_state
  m, spec = env.mj_model, env._spec
  priv = np.asarray(s.obs["privileged_state"])
  gyro_adr = m.sensor_adr[m.sensor(spec.gyro_sensor).id]
  np.testing.assert_allclose(priv[:, pl.slice("base_ang_vel")],
                             0.25 * np.asarray(d.sensordata[:, gyro_adr:gyro_adr + 3]),
                             rtol=1e-5, atol=1e-6)
  vi, qi = np.asarray(env._qvel_idx), np.asarray(env._qpos_idx)
  np.testing.assert_allclose(priv[:, pl.slice("joint_vel")], 0.05 * np.asarray(d.qvel[:, vi]),
                             rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(priv[:, pl.slice("joint_pos")],
                             np.asarray(d.qpos[:, qi]) - spec.default_joint_pos, atol=1e-6)
  site = m.site(spec.imu_site).id
  np.testing.assert_allclose(priv[:, pl.slice("projected_gravity")],
                             -np.asarray(d.site_xmat[:, site, 2, :]), atol=1e-6)
  root = m.body(spec.root_body).id
  lin = np.einsum("bji,bj->bi", np.asarray(d.xmat[:, root]), np.asarray(d.qvel[:, :3]))
  np.testing.assert_allclose(priv[:, pl.slice("base_lin_vel")], lin, atol=1e-6)
  np.testing.assert_allclose(priv[:, pl.slice("velocity_commands")],
                             np.asarray(s.info["command"]), atol=1e-7)
  # the proprio frame is the privileged frame plus bounded uniform noise
  state = np.asarray(s.obs["state"])
  for term, amp, scale in (("base_ang_vel", cfg.noise.base_ang_vel, 0.25),
                           ("projected_gravity", cfg.noise.projected_gravity, 1.0),
                           ("joint_pos", cfg.noise.joint_pos, 1.0),
                           ("joint_vel", cfg.noise.joint_vel, 0.05)):
    diff = np.abs(state[:, sl.slice(f"{term}@0")] - priv[:, pl.slice(term)])
    assert diff.max() <= amp * scale * (1 + 1e-4) + 1e-6, term
    assert diff.max() > 0.1 * amp * scale, term
  for term in ("velocity_commands", "actions"):
    np.testing.assert_array_equal(state[:, sl.slice(f"{term}@0")], priv[:, pl.slice(term)])
  # gait term: frequency 0.8 + 0.15 |vx|, offset 0.5, height 0.12, unit phase vector
  gait = state[:, sl.slice("gait")]
  cmd = np.asarray(s.info["command"])
  np.testing.assert_allclose(gait[:, 0], 0.8 + 0.15 * np.abs(cmd[:, 0]), rtol=1e-6)
  np.testing.assert_allclose(gait[:, 1:3], np.tile([0.5, 0.12], (NUM_ENVS, 1)), rtol=1e-6)
  np.testing.assert_allclose(gait[:, 3]**2 + gait[:, 4]**2, 1.0, rtol=1e-5)
  np.testing.assert_array_equal(gait, priv[:, pl.slice("gait")])


# ------------------------------------------------------------------ commands

def test_command_ranges_and_standing_fraction():
  env = envs.make(OLI)
  c = env.config.command
  cmds = np.asarray(jax.jit(jax.vmap(env.sample_command))(
      jax.random.split(jax.random.PRNGKey(3), 20000)))
  standing = np.all(cmds == 0, axis=1)
  assert abs(standing.mean() - c.standing_fraction) < 0.015
  moving = cmds[~standing]
  for i, (lo, hi) in enumerate((c.lin_vel_x, c.lin_vel_y, c.ang_vel_yaw)):
    assert moving[:, i].min() >= lo and moving[:, i].max() <= hi
    assert moving[:, i].min() < lo + 0.02 * (hi - lo)
    assert moving[:, i].max() > hi - 0.02 * (hi - lo)


def test_command_resampled_when_the_timer_runs_out(oli):
  resample_steps = int(round(10.0 / 0.01))
  s = oli.states[2]
  assert np.all(np.asarray(s.info["command_steps_left"]) == resample_steps - 2)
  left = jp.array([1, 1, 5, 5], dtype=jp.int32)
  s = s.replace(info={**s.info, "command_steps_left": left})
  n = oli.step(s, oli.zeros)
  np.testing.assert_array_equal(np.asarray(n.info["command_steps_left"]),
                                [resample_steps, resample_steps, 4, 4])
  old, new = np.asarray(s.info["command"]), np.asarray(n.info["command"])
  np.testing.assert_array_equal(new[2:], old[2:])
  assert not np.array_equal(new[:2], old[:2])
  # the observation shows the new command
  pl = oli.env.obs_layout["privileged_state"]
  np.testing.assert_array_equal(np.asarray(n.obs["privileged_state"])[:, pl.slice(
      "velocity_commands")], new)


def test_a_new_episode_keeps_or_resamples_the_restored_command(oli):
  # An episode's first step (time 0, after a reset or an auto-reset): the command is the
  # restored observation's; with command.resample_at_reset its timer runs out at that
  # step, so a new command follows.
  first = oli.states[0]
  assert np.all(np.asarray(oli.env._is_first_step(first.pipeline_state)))
  pl = oli.env.obs_layout["privileged_state"]
  shown = np.asarray(first.obs["privileged_state"])[:, pl.slice("velocity_commands")]
  resample_steps = int(round(10.0 / 0.01))
  for resample_at_reset, steps_left in ((False, resample_steps), (True, 1)):
    env = envs.make(OLI, command=dict(resample_at_reset=resample_at_reset))
    info = jax.vmap(env._restart_info_if_first)(dict(first.info), first.obs,
                                                first.pipeline_state)
    np.testing.assert_allclose(np.asarray(info["command"]), shown, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(np.asarray(info["command_steps_left"]), steps_left)
  with pytest.raises(TypeError, match="command.resample_at_reset' got 1"):
    envs.make(OLI, command=dict(resample_at_reset=1))


# ------------------------------------------------------------------ episodes

def test_truncation_by_episode_wrapper_is_not_termination(oli):
  dones = np.array([np.asarray(s.done) for s in oli.states[1:]])
  trunc = np.array([np.asarray(s.info["truncation"]) for s in oli.states[1:]])
  falls = np.array([np.asarray(s.metrics["termination/fall"]) for s in oli.states[1:]])
  assert falls.sum() == 0                              # standing robots do not fall
  np.testing.assert_array_equal(dones[:EPISODE_LENGTH - 1], 0)
  np.testing.assert_array_equal(dones[EPISODE_LENGTH - 1], 1)
  np.testing.assert_array_equal(trunc[EPISODE_LENGTH - 1], 1)
  # after the auto-reset the episode restarts: time, step counter, command timer
  after = oli.states[EPISODE_LENGTH + 1]
  np.testing.assert_allclose(np.asarray(after.pipeline_state.time), 0.01, atol=1e-6)
  np.testing.assert_array_equal(np.asarray(after.info["steps"]), 1)
  np.testing.assert_array_equal(np.asarray(after.info["command_steps_left"]), 999)
  np.testing.assert_array_equal(np.asarray(after.info["last_last_action"]), 0)


def test_fall_and_nonfinite_terminate_and_nans_never_leave(oli):
  s = oli.states[1]
  qpos = s.pipeline_state.qpos
  # env 0: lifted and turned on its side -> fall (tilt); env 1: NaN velocities
  side = jp.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])
  qpos = qpos.at[0, 2].set(2.0).at[0, 3:7].set(side)
  qvel = s.pipeline_state.qvel.at[1].set(jp.nan)
  s = s.replace(pipeline_state=s.pipeline_state.replace(qpos=qpos, qvel=qvel))
  n = oli.step(s, oli.zeros)
  np.testing.assert_array_equal(np.asarray(n.done), [1, 1, 0, 0])
  np.testing.assert_array_equal(np.asarray(n.info["truncation"]), 0)
  np.testing.assert_array_equal(np.asarray(n.metrics["termination/fall"]), [1, 0, 0, 0])
  np.testing.assert_array_equal(np.asarray(n.metrics["termination/nonfinite"]), [0, 1, 0, 0])
  for leaf in jax.tree_util.tree_leaves((n.obs, n.reward, n.metrics, n.pipeline_state)):
    assert np.all(np.isfinite(np.asarray(leaf)))
  # the env itself replaced the NaN state (the wrapper resets no info): env 1 starts a
  # fresh episode (full command timer) while env 0 (fall) and 2, 3 count down
  left = np.asarray(n.info["command_steps_left"])
  np.testing.assert_array_equal(left, [998, 1000, 998, 998])
  np.testing.assert_array_equal(np.asarray(n.info["last_action"])[1], 0)
  n2 = oli.step(n, oli.zeros)
  np.testing.assert_array_equal(np.asarray(n2.info["command_steps_left"])[:2], 999)
  np.testing.assert_array_equal(np.asarray(n2.info["steps"]), [1, 1, 3, 3])


def test_same_seed_same_rollout(oli):
  keys = jax.random.split(jax.random.PRNGKey(0), NUM_ENVS)
  a = jp.asarray(np.random.default_rng(1).uniform(-1, 1, (NUM_ENVS, oli.env.action_size)),
                 dtype=jp.float32)
  runs = []
  for k in (keys, keys, jax.random.split(jax.random.PRNGKey(1), NUM_ENVS)):
    s = oli.reset(k)
    for _ in range(3):
      s = oli.step(s, a)
    runs.append(s)
  for x, y in zip(jax.tree_util.tree_leaves(runs[0]), jax.tree_util.tree_leaves(runs[1])):
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
  assert not np.array_equal(np.asarray(runs[0].obs["state"]), np.asarray(runs[2].obs["state"]))


def test_reset_and_step_share_structure_one_compile(oli):
  s0, s1 = oli.states[0], oli.states[1]
  assert jax.tree_util.tree_structure(s0) == jax.tree_util.tree_structure(s1)
  for x, y in zip(jax.tree_util.tree_leaves(s0), jax.tree_util.tree_leaves(s1)):
    assert x.dtype == y.dtype and x.shape == y.shape
  assert oli.step._cache_size() == 1
  keys = set(s1.metrics)
  assert keys == {f"reward/{t}" for t in rewards.REWARD_TERMS} | {
      "kpi/lin_vel_error", "kpi/ang_vel_error", "kpi/base_speed", "kpi/command_speed",
      "termination/fall", "termination/nonfinite"}


# ------------------------------------------------------------------ randomisation

def test_domain_randomization_changes_each_env_model(oli):
  env, sys_v = oli.env, oli.wrapped._sys_v
  dr = env.config.domain_randomization
  floor = env._ids.floor_geom
  fr = np.asarray(sys_v.geom_friction[:, floor, 0])
  assert len(set(fr.tolist())) == NUM_ENVS
  assert fr.min() >= dr.floor_friction[0] and fr.max() <= dr.floor_friction[1]
  pairs = env._ids.floor_pairs
  assert pairs.size == 2
  np.testing.assert_array_equal(np.asarray(sys_v.pair_friction[:, pairs, 0]),
                                np.repeat(fr[:, None], pairs.size, axis=1))
  mass = np.asarray(sys_v.body_mass)
  assert np.all(np.std(mass[:, 1:], axis=0) > 0)
  kp = np.asarray(sys_v.actuator_gainprm[:, :, 0])
  np.testing.assert_allclose(np.asarray(sys_v.actuator_biasprm[:, :, 1]), -kp, rtol=1e-6)
  ratio = kp / env.mj_model.actuator_gainprm[:, 0]
  assert ratio.min() >= dr.kp_scale[0] - 1e-6 and ratio.max() <= dr.kp_scale[1] + 1e-6
  # the privileged state reads the model the wrapper swapped in
  pl = env.obs_layout["privileged_state"]
  priv = np.asarray(oli.states[0].obs["privileged_state"])
  np.testing.assert_allclose(priv[:, pl.slice("friction")][:, 0], fr, rtol=1e-6)
  root = env.mj_model.body(env._spec.root_body).id
  off = priv[:, pl.slice("mass_offsets")]
  np.testing.assert_allclose(off[:, 0], mass[:, root] - env.mj_model.body_mass[root],
                             rtol=1e-5, atol=1e-5)
  assert np.all((off[:, 0] >= dr.base_mass_offset[0]) & (off[:, 0] <= dr.base_mass_offset[1]))
  assert np.all(np.abs(off[:, 1:]) <= dr.base_com_offset[1] + 1e-6)
  contact = priv[:, pl.slice("feet_contact")]
  np.testing.assert_array_equal(contact, 1.0)         # standing on both feet
  assert env.randomization_fn is not None
  assert envs.make(OLI, domain_randomization=dict(enabled=False)).randomization_fn is None


# ------------------------------------------------------------------ physics

def test_mjx_zero_action_rollout_matches_mujoco_c(oli):
  """Env 0 of the randomised batch against MuJoCo C with the same parameters, from the
  same reset state, 0.5 s of zero actions (ctrl = default pose at every substep)."""
  env = oli.env
  from robots.oli import load_model
  m = load_model()
  m.opt.timestep = env.config.sim_dt
  sys_v = oli.wrapped._sys_v
  for name in ("geom_friction", "pair_friction", "body_mass", "body_inertia", "body_ipos",
               "actuator_gainprm", "actuator_biasprm"):
    getattr(m, name)[:] = np.asarray(getattr(sys_v, name)[0])
  d = mujoco.MjData(m)
  s0 = oli.states[0].pipeline_state
  d.qpos[:] = np.asarray(s0.qpos[0])
  d.qvel[:] = np.asarray(s0.qvel[0])
  d.ctrl[:] = env._spec.default_joint_pos
  worst = 0.0
  for t in range(1, COMPARE_STEPS + 1):
    mujoco.mj_step(m, d, nstep=env.n_substeps)
    mjx_qpos = np.asarray(oli.states[t].pipeline_state.qpos[0])
    worst = max(worst, np.abs(mjx_qpos - d.qpos).max())
  print(f"MJX vs MuJoCo C, max |qpos| difference over 0.5 s: {worst:.2e}")
  assert worst < 1e-3, worst
  assert abs(d.qpos[2] - s0.qpos[0, 2]) < 0.05     # it stood


def test_physics_options_reach_the_model():
  """The speed levers of docs/performance.md end up in the MuJoCo model MJX is built from."""
  fast = envs.make(OLI, sim_dt=0.005, physics=dict(iterations=4, ls_iterations=8,
                                                   cone="elliptic", self_collisions=False))
  m = fast.mj_model
  assert fast.n_substeps == 2 and m.opt.timestep == 0.005
  assert (m.opt.iterations, m.opt.ls_iterations) == (4, 8)
  assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
  floor = m.geom("floor").id
  assert m.npair == 2 and all(floor in pair for pair in zip(m.pair_geom1, m.pair_geom2))
  default = envs.make(OLI).mj_model
  assert default.npair == 7   # feet-floor + 5 leg self-collision pairs
  assert default.opt.jacobian == physics.resolve_jacobian("auto", jax.default_backend())
  # auto: sparse on XLA:CPU (faster; dense deadlocks jaxlib 0.10 from 64 envs), else MuJoCo's
  assert physics.resolve_jacobian("auto", "cpu") == mujoco.mjtJacobian.mjJAC_SPARSE
  assert physics.resolve_jacobian("auto", "gpu") == mujoco.mjtJacobian.mjJAC_AUTO
  assert physics.resolve_jacobian("dense", "cpu") == mujoco.mjtJacobian.mjJAC_DENSE
  with pytest.raises(TypeError, match=r"physics\.self_collisions' got 'no'"):
    envs.make(OLI, physics=dict(self_collisions="no"))
  # only the sensors the task reads are simulated (MJX evaluates all at every substep)
  assert [default.sensor(i).name for i in range(default.nsensor)] == [
      "imu_gyro", "left_foot_contact", "right_foot_contact"]
  # Euler's implicit damping: off where no DoF is damped (as MuJoCo C skips it), else kept
  eulerdamp = mujoco.mjtDisableBit.mjDSBL_EULERDAMP
  assert default.opt.disableflags & eulerdamp
  damped = mujoco.MjModel.from_xml_string(
      '<mujoco><worldbody><body><joint damping="0.1"/><geom size="0.1"/></body>'
      '</worldbody></mujoco>')
  physics.apply_physics_options(damped, envs.default_config(OLI))
  assert not damped.opt.disableflags & eulerdamp


def test_physics_matmul_precision_pins_every_dot_of_the_step():
  """On NVIDIA GPUs JAX's default matmul precision is TF32; the setting reaches every
  dot of the MJX step (lowered only: the precision is fixed at trace time)."""
  env = envs.make(OLI, physics=dict(matmul_precision="highest"))
  data = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).pipeline_state
  text = jax.jit(env.simulate).lower(data).as_text()
  precisions = re.findall(r"stablehlo\.dot_general.*?precision = \[(\w+), (\w+)\]", text)
  assert len(precisions) == text.count("stablehlo.dot_general") > 10
  assert set(precisions) == {("HIGHEST", "HIGHEST")}


# ------------------------------------------------------------------ every task

@pytest.fixture(scope="module", params=[ROUGH, G1])
def batched(request):
  env = envs.make(request.param)
  reset = jax.jit(jax.vmap(env.reset))
  step = jax.jit(jax.vmap(env.step))
  s = reset(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
  states = [s]
  a = jp.zeros((NUM_ENVS, env.action_size))
  for _ in range(10):
    states.append(step(states[-1], a))
  return types.SimpleNamespace(name=request.param, env=env, step=step, states=states)


def test_jit_vmap_step_ten_steps(batched):
  env, last = batched.env, batched.states[-1]
  assert last.obs["state"].shape == (NUM_ENVS,) + env.observation_size["state"]
  assert last.obs["privileged_state"].shape == (NUM_ENVS,) + env.observation_size[
      "privileged_state"]
  for leaf in jax.tree_util.tree_leaves(last):
    assert np.all(np.isfinite(np.asarray(leaf)))
  np.testing.assert_array_equal(np.asarray(last.done), 0)
  np.testing.assert_allclose(np.asarray(last.pipeline_state.time), 10 * env.dt, rtol=1e-5)
  assert batched.step._cache_size() == 1


@pytest.mark.parametrize("batched", [ROUGH], indirect=True)
def test_rough_spawns_on_terrain_and_scans_it(batched):
  env = batched.env
  s0, last = batched.states[0], batched.states[-1]
  pl = env.obs_layout["privileged_state"]
  scan0 = np.asarray(s0.obs["privileged_state"][:, pl.slice("height_samples")])
  np.testing.assert_allclose(scan0, 0.0, atol=0.02)     # flat spawn pad, nominal height
  xy = np.asarray(s0.pipeline_state.qpos[:, :2])
  assert len({tuple(np.round(p, 1)) for p in xy}) > 1  # different tiles
  m = env.mj_model
  assert m.geom_type[env._ids.floor_geom] == mujoco.mjtGeom.mjGEOM_HFIELD
  # the robot stands on the heightfield, not below it
  height = np.asarray(last.pipeline_state.qpos[:, 2])
  base_rel = np.asarray(jax.vmap(env._terrain_height)(last.pipeline_state.qpos[:, :2]))
  assert np.all(height - base_rel > 0.8 * env.config.reward.base_height_target)


@pytest.mark.parametrize("batched", [ROUGH], indirect=True)
def test_rough_curriculum_moves_envs_between_levels_at_episode_start(batched):
  """Env 0 walked past half a tile (up), env 1 less than half its commanded distance
  (down), env 2 neither, env 3 solved the hardest level (a random one). The first step of
  the next episode moves each onto its new level's tile; later steps keep the level."""
  env, step = batched.env, batched.step
  tr = env.config.terrain
  top = tr.num_levels - 1
  s0 = batched.states[0]  # time 0: what AutoResetWrapper restores
  kind = np.asarray(s0.info["terrain_type"])
  start = np.array([1, 1, 1, top], np.int32)
  walked = np.array([tr.tile_size, 0.5, 0.0, tr.tile_size], np.float32)
  commanded = np.array([0.0, 5.0, 0.0, 0.0], np.float32)
  info = dict(s0.info, terrain_level=jp.asarray(start), walked=jp.asarray(walked),
              commanded_distance=jp.asarray(commanded))
  nxt = step(s0.replace(info=info), jp.zeros((NUM_ENVS, env.action_size)))
  level = np.asarray(nxt.info["terrain_level"])
  np.testing.assert_array_equal(level[:3], [2, 0, 1])
  assert 0 <= level[3] <= top
  np.testing.assert_array_equal(np.asarray(nxt.metrics[velocity.METRIC_TERRAIN_LEVEL]), level)
  centers = env._terrain.tile_centers[level, kind]
  xy = np.asarray(nxt.pipeline_state.qpos[:, :2])
  np.testing.assert_allclose(xy, centers, atol=0.05)   # one 10 ms step from the pad centre
  np.testing.assert_allclose(np.asarray(nxt.info["origin_xy"]), centers, atol=1e-5)
  assert np.all(np.asarray(nxt.info["walked"]) < 0.05)
  assert np.all(np.asarray(nxt.info["commanded_distance"]) < 0.02)  # one step's worth
  later = batched.states[-1]
  # float32 given: a weakly typed array would recompile the step (70 s on CPU)
  info = dict(later.info, walked=jp.full((NUM_ENVS,), 2.0 * tr.tile_size, jp.float32))
  moved = step(later.replace(info=info), jp.zeros((NUM_ENVS, env.action_size)))
  np.testing.assert_array_equal(np.asarray(moved.info["terrain_level"]),
                                np.asarray(later.info["terrain_level"]))
  assert step._cache_size() == 1  # both calls reused the fixture's program


def test_terrain_next_level_rule():
  from envs import terrain
  level = jp.array([0, 2, 2, 2, 4, 0])
  walked = jp.array([4.5, 4.5, 1.0, 3.0, 5.0, 0.0])
  commanded = jp.array([0.0, 20.0, 5.0, 5.0, 0.0, 3.0])
  got = terrain.next_level(level, walked, commanded, tile_size=8.0, num_levels=5,
                           random_level=jp.full(6, 3))
  # up (even when commanded farther), down, stay, past the top -> random, floor at 0
  np.testing.assert_array_equal(np.asarray(got), [1, 3, 1, 2, 3, 0])


# ------------------------------------------------------------------ terrain

def test_terrain_is_deterministic_and_the_hfield_holds_it():
  from envs import terrain
  cfg = terrain.default_terrain_config()
  a, b = terrain.generate(cfg), terrain.generate(cfg)
  np.testing.assert_array_equal(a.heights, b.heights)
  cfg.seed = 1
  assert not np.array_equal(terrain.generate(cfg).heights, a.heights)
  env = envs.make(ROUGH)
  m = env.mj_model
  hf = m.hfield_data.reshape(m.hfield_nrow[0], m.hfield_ncol[0])
  floor = env._ids.floor_geom
  world = hf * m.hfield_size[0][2] + m.geom_pos[floor][2]
  np.testing.assert_allclose(world, a.heights, atol=1e-5)
  # MuJoCo's own ray cast agrees with the env's bilinear lookup
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  for xy in ((1.23, -3.21), (8.7, 9.1), (-5.55, 0.35)):
    dist = mujoco.mj_ray(m, d, np.array([xy[0], xy[1], 5.0]), np.array([0.0, 0.0, -1.0]),
                         None, 1, -1, np.zeros(1, np.int32))
    np.testing.assert_allclose(5.0 - dist, float(env._terrain_height(jp.asarray(xy))),
                               atol=2e-3)


def test_rough_scene_rejects_feet_mjx_cannot_collide_with_a_heightfield(tmp_path):
  from envs import terrain
  xml = tmp_path / "cyl.xml"
  xml.write_text("""<mujoco><worldbody><geom name="floor" type="plane" size="1 1 .1"/>
    <body pos="0 0 1"><freejoint/><geom name="foot" type="cylinder" size=".05 .05"/></body>
    </worldbody><contact><pair geom1="floor" geom2="foot"/></contact></mujoco>""")
  cfg = terrain.default_terrain_config()
  cfg.num_levels, cfg.types = 1, ("random_noise",)
  with pytest.raises(ValueError, match="foot"):
    terrain.rough_scene(xml, terrain.generate(cfg))


# ------------------------------------------------------------------ MuJoCo Warp backend

def test_warp_buffers_bound_the_pairs_contacts():
  # G1: 8 foot spheres on the plane (1 contact each) + 7 capsule self pairs (2 each);
  # Oli: 2 foot boxes on the plane (4 each) + 5 capsule pairs; 4 rows per pyramidal contact
  g1, oli = envs.make(G1), envs.make(OLI)
  limited = lambda env: int(env.mj_model.jnt_limited.sum())  # noqa: E731
  assert physics.warp_buffer_sizes(g1.mj_model, g1.config) == (22, 88 + limited(g1))
  assert physics.warp_buffer_sizes(oli.mj_model, oli.config) == (18, 72 + limited(oli))
  cfg = envs.default_config(OLI)
  cfg.physics.update(warp_contacts_per_env=5, warp_constraints_per_env=7)
  assert physics.warp_buffer_sizes(oli.mj_model, cfg) == (5, 7)


def test_auto_impl_is_warp_on_one_gpu_only(capsys):
  assert physics.resolve_impl("auto", "gpu", warp=True) == "warp"
  assert physics.resolve_impl("auto", "gpu", warp=True, num_devices=2) == "jax"
  assert physics.resolve_impl("warp", "gpu", warp=True, num_devices=2) == "warp"  # refused later
  assert physics.resolve_impl("auto", "cpu", warp=True) == "jax"
  assert physics.resolve_impl("jax", "gpu", warp=True) == "jax"
  assert physics.resolve_impl("warp", "cpu", warp=True) == "warp"
  assert capsys.readouterr().out == ""
  assert physics.resolve_impl("auto", "gpu", warp=False) == "jax"
  assert "warp-lang does not load" in capsys.readouterr().out
  # the env holds the backend it runs (the trainer, the bench and the evaluator read it)
  assert physics_impl(envs.make(OLI, physics=dict(impl="auto"))) == "jax"
  with pytest.raises(ValueError, match=r"'physics\.impl' got 'wrap'.*'auto'"):
    envs.make(OLI, physics=dict(impl="wrap"))


@pytest.mark.skipif(physics.warp_installed(), reason="warp-lang is installed")
def test_warp_impl_without_warp_lang_fails_naming_the_key():
  with pytest.raises(ValueError, match=r"'physics\.impl' got 'warp'.*warp-lang"):
    envs.make(OLI, physics=dict(impl="warp"))


@pytest.mark.warp
@pytest.mark.parametrize("batched", [G1], indirect=True)
def test_warp_physics_matches_mjx_jax_and_replaces_a_nonfinite_state(batched):
  warp = envs.make(G1, physics=dict(impl="warp")).for_batch(NUM_ENVS)
  step = jax.jit(jax.vmap(warp.step))
  last = jax.jit(jax.vmap(warp.reset))(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
  zeros = jp.zeros((NUM_ENVS, warp.action_size))
  for _ in range(10):   # as the `batched` fixture's MJX-JAX rollout
    last = step(last, zeros)
  ref = batched.states[-1]
  np.testing.assert_allclose(np.asarray(last.pipeline_state.qpos),
                             np.asarray(ref.pipeline_state.qpos), atol=1e-3)
  np.testing.assert_allclose(np.asarray(last.reward), np.asarray(ref.reward), atol=1e-4)
  np.testing.assert_array_equal(np.asarray(last.metrics["physics/buffer_overflow"]), 0)
  nan = step(last.replace(pipeline_state=last.pipeline_state.replace(
      qvel=last.pipeline_state.qvel.at[1].set(jp.nan))), zeros)
  assert step._cache_size() == 1
  np.testing.assert_array_equal(np.asarray(nan.metrics["termination/nonfinite"]), [0, 1, 0, 0])
  for leaf in jax.tree_util.tree_leaves((nan.obs, nan.pipeline_state.qpos,
                                         nan.pipeline_state.qvel)):
    assert np.all(np.isfinite(np.asarray(leaf)))


@pytest.mark.warp
def test_warp_buffers_fail_below_the_stand_pose_and_report_an_overflow(capfd):
  # a standing G1 touches the floor with 8 foot spheres
  with pytest.raises(ValueError, match=r"'physics\.warp_contacts_per_env' got 4.*>= 8"):
    envs.make(G1, physics=dict(impl="warp", warp_contacts_per_env=4))
  # a batch of 4 envs on a contact pool sized for one: 22 < 4 * 8 (for_batch sizes a copy;
  # the env it was called on stays sized for one)
  env = envs.make(G1, physics=dict(impl="warp", iterations=1))
  env.for_batch(NUM_ENVS)
  step = jax.jit(jax.vmap(env.step))
  s = step(jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS)),
           jp.zeros((NUM_ENVS, env.action_size)))
  np.testing.assert_array_equal(np.asarray(s.metrics["physics/buffer_overflow"]), 1)
  # the metric is the report: MuJoCo Warp's kernels print nothing, neither for the
  # overflow nor for the solver cap of 1 iteration (a printf per env and substep)
  ctypes.CDLL(None).fflush(None)
  assert "please increase" not in capfd.readouterr().out
