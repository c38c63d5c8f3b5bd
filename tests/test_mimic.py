"""The motion-imitation tasks: layouts, reward terms, start sampling, terminations, the
clip's end as a time-out, user clips through `motions=`, and a CLI run."""

from __future__ import annotations

import pathlib

import jax
import jax.numpy as jp
import numpy as np
import pytest
from brax import math as brax_math

import envs
from envs.mimic.reference import Bins
from envs.motions import load_clip, save_clip
from envs.motions.library import library_files
from pvp_jax import evaluate, train
from pvp_jax.config import SRL_METHODS, ConfigError
from pvp_jax.logger import read_metrics
from pvp_jax.training import make_trainer, wrap_env

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHORT_FRAMES = 30


@pytest.fixture(scope="module")
def short_clip(tmp_path_factory) -> pathlib.Path:
  """The first 0.3 s of Oli's walk, as a user's clip file."""
  clip = load_clip(library_files("oli")[0])
  keep = slice(0, SHORT_FRAMES)
  short = clip.replace(**{k: getattr(clip, k)[keep] for k in (
      "joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w",
      "body_ang_vel_w")}, meta={**clip.meta, "name": "short_walk"})
  return save_clip(short, tmp_path_factory.mktemp("clips") / "short_walk.npz")


@pytest.fixture(scope="module")
def short_env(short_clip):
  return envs.make("LimX-Oli-31dof-Mimic", motions=str(short_clip),
                   domain_randomization={"enabled": False}, noise={"enabled": False})


@pytest.mark.parametrize("name, proprio, privileged", [
    ("LimX-Oli-31dof-Mimic", 168, 3 + 3 + 1 + 32 + 6 + 3 + 4 * 31 + 69),
    ("Unitree-G1-29dof-Mimic", 158, 3 + 3 + 1 + 30 + 6 + 3 + 4 * 29 + 65)])
def test_observation_layouts(name, proprio, privileged):
  env = envs.make(name)
  state, priv = env.obs_layout["state"], env.obs_layout["privileged_state"]
  assert state.size == proprio and priv.size == privileged   # the paper's 168 for Oli
  assert state.names == ("base_ang_vel", "projected_gravity", "joint_pos", "joint_vel",
                         "actions", "reference")
  assert {"base_lin_vel", "base_orientation", "previous_actions", "mass_offsets"} <= set(priv.names)
  assert set(state.names) <= set(priv.names)   # PvP's o inside s
  assert env.num_clips == len(library_files(env.config.robot))
  assert env.observation_size["state"] == (proprio,)


def test_user_clips_and_bad_motions(short_env, short_clip, tmp_path):
  assert short_env.clip_names == ("short_walk",)
  both = envs.make("LimX-Oli-31dof-Mimic", motions=f"{short_clip},{short_clip.parent}")
  assert both.clip_names == ("short_walk", "short_walk")
  with pytest.raises(ConfigError, match="motions.*nowhere.npz"):
    envs.make("LimX-Oli-31dof-Mimic", motions=str(tmp_path / "nowhere.npz"))
  with pytest.raises(ConfigError, match="motions.*robot is 'oli'"):
    envs.make("Unitree-G1-29dof-Mimic", motions=str(short_clip))
  with pytest.raises(ConfigError, match="start.uniform_fraction"):
    envs.make("LimX-Oli-31dof-Mimic", start={"uniform_fraction": 1.5})


@pytest.fixture(scope="module")
def short_rollout(short_clip):
  """Two envs on the short clip, terminations loosened so that nothing but the clip's
  end stops an episode, run past the end: (env, reset state, per-step records)."""
  env = envs.make("LimX-Oli-31dof-Mimic", motions=str(short_clip),
                  domain_randomization={"enabled": False}, noise={"enabled": False},
                  termination={"anchor_height": 10.0, "anchor_orientation": 2.0,
                               "end_effector_height": 10.0, "min_base_height": 0.01,
                               "max_tilt": 3.1})
  wrapped = wrap_env(env, episode_length=1000, num_envs_total=2)
  state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
  initial = state
  step = jax.jit(wrapped.step)
  action = jp.zeros((2, env.action_size))
  records = []
  for _ in range(SHORT_FRAMES + 2):
    state = step(state, action)
    records.append({k: np.asarray(v) for k, v in (
        ("done", state.done), ("truncation", state.info["truncation"]),
        ("completed", state.metrics["kpi/clip_completed"]),
        ("frame", state.info["frame"]), ("obs", state.obs["state"]))})
  return env, initial, {k: np.stack([r[k] for r in records]) for k in records[0]}


def test_perfect_tracking_gives_each_tracking_term_its_maximum(short_env, short_rollout):
  _, initial, _ = short_rollout
  state = jax.tree_util.tree_map(lambda x: x[0], initial)  # env 0 at its reference's pose
  data = state.pipeline_state
  q = short_env._measure(data)
  ref = short_env.reference(state.info)
  keypoints = data.xpos[short_env._keypoint_bodies]
  root_quat = data.qpos[3:7]
  terms = short_env._reward_terms(q, q["joint_vel"], root_quat, keypoints, ref, jp.zeros(31),
                                  jp.zeros(31))
  for term in ("joint_pos_tracking", "feet_distance_tracking", "waist_tracking",
               "anchor_pos_tracking", "anchor_ori_tracking", "body_pos_tracking"):
    assert float(terms[term]) == pytest.approx(1.0, abs=1e-4), term
  # The whole robot 1 m away and turned 90 degrees: its root is off, its pose is not.
  turn = jp.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
  root = keypoints[short_env.keypoint_names.index("pelvis")]
  rz = jp.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
  moved = (keypoints - root) @ rz.T + root + jp.array([1.0, 0.0, 0.0])
  moved_quat = brax_math.quat_mul(turn, root_quat)
  terms = short_env._reward_terms(q, q["joint_vel"], moved_quat, moved, ref, jp.zeros(31),
                                  jp.zeros(31))
  assert float(terms["body_pos_tracking"]) == pytest.approx(1.0, abs=1e-4)
  assert float(terms["anchor_pos_tracking"]) < 1e-4       # exp(-1 / 0.3^2)
  assert float(terms["anchor_ori_tracking"]) < 1e-4       # exp(-(pi/2)^2 / 0.4^2)
  kpis = short_env._kpis(q, keypoints, ref)
  assert float(kpis["kpi/keypoint_error"]) < 1e-3 and float(kpis["kpi/joint_pos_error"]) < 1e-5
  assert not bool(short_env._tracking_lost(data, q, keypoints, ref))
  # The root 0.3 m above its reference: lost (BeyondMimic's 0.25 m).
  lifted = data.replace(xpos=data.xpos.at[:, 2].add(0.3))
  assert bool(short_env._tracking_lost(lifted, q, lifted.xpos[short_env._keypoint_bodies], ref))
  # The proprio reference term of a robot on its reference: identity orientation.
  term = state.obs["state"][short_env.obs_layout["state"].slice("reference")]
  np.testing.assert_allclose(term[62:68], [1, 0, 0, 1, 0, 0], atol=1e-5)


def test_start_bins_and_adaptive_sampling():
  bins = Bins.of([250, 40], bin_frames=100)   # clip 0: starts 0-248, clip 1: 0-38
  assert bins.count == 4
  np.testing.assert_array_equal(bins.clip, [0, 0, 0, 1])
  np.testing.assert_array_equal(bins.start, [0, 100, 200, 0])
  np.testing.assert_array_equal(bins.size, [100, 100, 49, 39])
  assert int(bins.bin_of(0, 150)) == 1 and int(bins.bin_of(1, 39)) == 3
  keys = jax.random.split(jax.random.PRNGKey(0), 4000)
  draw = jax.vmap(lambda k, f: bins.sample(k, f, 0.0, (1.0, 0.5)), in_axes=(0, None))
  clips, frames = draw(keys, jp.array([0.0, 0.0, 1.0, 0.0]))  # failures in bin 2
  in_bin = lambda b: np.mean((np.asarray(clips) == 0) & (np.asarray(frames) // 100 == b))
  assert in_bin(2) == pytest.approx(1 / 1.5, abs=0.03)   # its own failure
  assert in_bin(1) == pytest.approx(0.5 / 1.5, abs=0.03)  # the bin before it, kernel 0.5
  clips, frames = draw(keys, jp.zeros(4))                  # no failures yet: uniform bins
  assert np.mean(np.asarray(clips) == 1) == pytest.approx(0.25, abs=0.03)
  assert np.all(np.asarray(frames) <= np.where(np.asarray(clips) == 0, 248, 38))


def test_clip_end_is_a_time_out(short_rollout):
  env, _, rec = short_rollout
  assert np.isfinite(rec["obs"]).all()
  for i in range(2):
    t = int(rec["done"][:, i].argmax())   # each env's first episode ends ...
    assert rec["done"][t, i] == 1.0
    # ... at its clip's last frame, as a time-out (truncated, bootstrapped), completed
    assert rec["frame"][t, i] == SHORT_FRAMES - 1
    assert rec["truncation"][t, i] == rec["completed"][t, i] == 1.0
    assert not rec["done"][:t, i].any() and not rec["completed"][:t, i].any()


def test_every_method_builds_a_mimic_trainer():
  config = train.load_config(str(ROOT / "experiments" / "mimic.py"), {"smoke": True})
  for method in (*SRL_METHODS, "tsd"):
    c = train.load_config(str(ROOT / "experiments" / "mimic.py"),
                          {"smoke": True, "srl.method": method})
    trainer = make_trainer(c)
    assert trainer.proprio_dim == 168
    if method == "pvp":
      assert len(trainer.pvp_indices) == 3 + 6   # root linear velocity and orientation
  assert config.env.overrides.motions == "library"


@pytest.fixture(scope="module")
def mimic_run(tmp_path_factory):
  workdir = tmp_path_factory.mktemp("mimic_run")
  config = train.load_config(str(ROOT / "experiments" / "mimic.py"),
                             {"smoke": True, "srl.method": "pvp"})
  return workdir, train.run(config, workdir, progress=False)


def test_smoke_run_of_the_mimic_experiment(mimic_run):
  workdir, last = mimic_run
  records = read_metrics(workdir)
  assert len(records) == 2
  assert np.isfinite(records[0]["srl/loss"])
  for key in ("env/reward/joint_pos_tracking", "env/kpi/keypoint_error",
              "env/kpi/clip_completed"):
    assert key in last and np.isfinite(last[key]), key


def test_evaluate_a_mimic_policy(mimic_run, short_clip):
  """The MJX side (the reference side's rollout is the velocity tests' machinery; here
  it is only built, on the mimic task)."""
  workdir, _ = mimic_run
  result = evaluate.evaluate(workdir / "policy.msgpack", "mjx", num_envs=2, seconds=0.4,
                             sets={"env.overrides.motions": str(short_clip)}, progress=False)
  assert result["episode_length"] >= SHORT_FRAMES   # long enough for the clip to end
  kpis = result["kpis"]["mjx"]
  assert 0.0 <= kpis["success_rate"] <= 1.0 and kpis["keypoint_error_mm"] > 0
  assert kpis["lin_vel_error"] is None   # a velocity KPI: not this task's
  clip = result["per_clip"]["mjx"]["short_walk"]
  assert clip["seconds"] == pytest.approx(0.8, abs=0.02)   # both envs play it
  assert "keypoint_error_mm" in evaluate.format_table(result)
  config = train.saved_config(workdir)
  cfg = evaluate.eval_env_config(config, {"env.overrides.motions": str(short_clip)})
  reference = evaluate.reference_env_class(type(envs.make(config.env.name, config=cfg)))(
      evaluate.nominal_physics(cfg, envs.default_config(config.env.name)))
  assert reference.clip_names == ("short_walk",) and reference.stepper.nstep == 10
