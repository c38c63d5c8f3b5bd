"""Exported policies and the MJX vs MuJoCo C evaluator (pvp_jax.policy, pvp_jax.evaluate).

Oli compiles cost ~30 s each on a 2-core CPU, so one module fixture runs the CLI once on
Oli (2 envs, 10 control steps, both physics, trajectories saved) and the reference
tests read its output; everything else uses the pure-JAX pointmass task.
"""

from __future__ import annotations

import json
import pathlib
import re
import subprocess
import sys

import jax
import numpy as np
import pytest
from flax import serialization

import envs
from pvp_jax import evaluate, policy, train
from pvp_jax.checkpoint import Checkpointer
from pvp_jax.training import make_trainer

ROOT = pathlib.Path(__file__).resolve().parents[1]
OLI = "LimX-Oli-31dof-Velocity"
# the KPIs of a velocity task's run without held commands (--command adds COMMAND_KPIS)
KPIS = tuple(k for k in evaluate.DEFAULT_TOLERANCES
             if k not in evaluate.MIMIC_KPIS + evaluate.COMMAND_KPIS)
# qpos agreement (m, rad) of MJX (float32) and MuJoCo C (float64) at the same dt and
# solver iterations over 10 control steps. Open loop the two agree to float32 rounding
# (~3e-7); closed loop the policy sees the documented one-substep kinematics lag and
# the gap grows to ~1e-5. Halving the C timestep moves qpos by 3e-4..6e-4 within one
# control step, so 1e-4 separates "same physics" from "other physics".
QPOS_TOL = 1e-4


@pytest.fixture(scope="module")
def pointmass_policy(tmp_path_factory):
  """A 2-iteration PvP run (zero slot + observation normaliser) through `train.run`, which
  writes policy.msgpack; with the trainer and the state of its last checkpoint."""
  workdir = tmp_path_factory.mktemp("pm")
  config = train.load_config(str(ROOT / "experiments" / "pointmass.py"), {
      "num_envs": 4, "num_steps": 4, "num_iterations": 2, "log.every": 1,
      "checkpoint.every": 1, "srl.method": "pvp", "normalize_observations": True,
      "network.policy_encoder": (32, 16), "network.value_encoder": (16,),
      "network.policy_head": (16,), "network.value_head": (16,),
      "srl.pvp.predictor_hidden": 16, "log.tensorboard": False})
  train.run(config, workdir, progress=False)
  trainer = make_trainer(config)
  checkpointer = Checkpointer(workdir)
  state, meta = checkpointer.restore(trainer.init())
  checkpointer.close()
  assert meta["iteration"] == 2
  return trainer, state, workdir / policy.POLICY_FILE


def test_the_run_policy_acts_like_the_trainer_at_its_last_checkpoint(pointmass_policy):
  trainer, state, path = pointmass_policy
  assert path.stat().st_size < 100_000
  loaded = policy.load_policy(path)
  assert (loaded.env_name, loaded.proprio_dim, loaded.action_dim) == (
      "PointMass-Velocity", trainer.proprio_dim, 2)
  assert loaded.pvp_slot == len(trainer.pvp_indices) > 0
  assert loaded.config.srl.method == "pvp" and loaded.metadata["pvp_jax_version"]
  proprio = 3.0 * jax.random.normal(jax.random.PRNGKey(1), (16, trainer.proprio_dim))
  expected = jax.jit(trainer.policy_fn(trainer.deploy_params(state, 0)))(proprio)
  np.testing.assert_array_equal(jax.jit(loaded.act)(proprio), expected)
  # The normaliser is part of the file: the trained statistics are not the identity.
  assert not np.allclose(loaded.params["obs_std"], 1.0)


def test_bad_policy_files_fail_naming_the_file_and_the_difference(pointmass_policy, tmp_path):
  trainer, state, path = pointmass_policy
  with pytest.raises(FileNotFoundError, match="nothere.msgpack does not exist"):
    policy.load_policy(tmp_path / "nothere.msgpack")
  truncated = tmp_path / "truncated.msgpack"
  truncated.write_bytes(path.read_bytes()[:200])
  with pytest.raises(policy.PolicyError, match="truncated.msgpack is unreadable"):
    policy.load_policy(truncated)
  other = tmp_path / "other.msgpack"
  other.write_bytes(serialization.msgpack_serialize({"format": "something else"}))
  with pytest.raises(policy.PolicyError, match="other.msgpack is not a pvp_jax policy"):
    policy.load_policy(other)
  # Parameters of another network under this config: refused, naming the leaf and shapes.
  payload = policy.read_policy_file(path)
  kernel = payload["params"]["actor"]["policy_encoder"]["params"]["dense_0"]["kernel"]
  payload["params"]["actor"]["policy_encoder"]["params"]["dense_0"]["kernel"] = kernel[:, :5]
  wrong = tmp_path / "wrong_shape.msgpack"
  wrong.write_bytes(serialization.msgpack_serialize(payload))
  with pytest.raises(policy.PolicyError, match=r"wrong_shape.msgpack: parameters do not fit"
                     r".*dense_0.*kernel.*file has shape \[32, 5\].*needs \[32, 32\]"):
    policy.load_policy(wrong)
  payload = policy.read_policy_file(path)
  payload["proprio_dim"] = 7
  wrong.write_bytes(serialization.msgpack_serialize(payload))
  with pytest.raises(policy.PolicyError, match="proprio_dim: file 7, network 30"):
    policy.load_policy(wrong)


# ------------------------------------------------------------------- CLI, pointmass


def _cli_error(capsys, argv) -> str:
  with pytest.raises(SystemExit) as e:
    evaluate.main(argv)
  assert e.value.code == 2
  return capsys.readouterr().err


@pytest.mark.parametrize("flags, message", [
    (["--physics", "fast"], "--physics: invalid choice: 'fast'"),
    (["--num-envs", "0"], "--num-envs got 0; allowed: an integer >= 1"),
    (["--seconds", "0"], "--seconds got 0.0; allowed: a number > 0"),
    (["--seconds", "0.01"], "--seconds got 0.01; allowed: at least one control step"),
    (["--set", "num_envs=3"], "--set num_envs=3: allowed keys are env.overrides"),
    (["--set", "env.overrides.dtt=0.1"], "--set env.overrides.dtt=0.1: unknown config key "
                                         "'dtt'; allowed here: .*'dt'"),
    (["--set", "env.overrides.history=2"], r"proprio dim 12 .* takes 30"),
    (["--tolerance", "speed=1,2"], "--tolerance 'speed=1,2': expected KPI=ABS,REL"),
    (["--physics", "both"], "env 'PointMass-Velocity' has no MuJoCo physics.*allowed for "
                            "it: --physics mjx"),
    (["--physics", "reference", "--keep-randomization"],
     "--keep-randomization with --physics reference.*mjx only"),
])
def test_cli_rejects_bad_flags(pointmass_policy, capsys, flags, message):
  _, _, path = pointmass_policy
  err = _cli_error(capsys, ["--policy", str(path), "--physics", "mjx", *flags])
  *usage, line = err.strip().splitlines()
  assert re.search(message, line), err
  # the message alone, but after argparse's usage where argparse itself refuses a flag
  assert not usage or usage[0].startswith("usage:"), err
  assert bool(usage) == ("invalid choice" in message), err


def test_cli_missing_policy_and_happy_path_in_a_subprocess(pointmass_policy, tmp_path):
  _, _, path = pointmass_policy
  cmd = [sys.executable, "-m", "pvp_jax.evaluate", "--physics", "mjx", "--num-envs", "3",
         "--seconds", "1"]
  bad = subprocess.run(cmd + ["--policy", str(tmp_path / "none.msgpack")], capture_output=True,
                       text=True, timeout=300)
  assert bad.returncode == 2 and "none.msgpack: no such file" in bad.stderr
  assert bad.stderr.splitlines() == [bad.stderr.strip()], bad.stderr[-3000:]
  out = tmp_path / "kpis.json"
  ok = subprocess.run(cmd + ["--policy", str(path), "--out", str(out)], capture_output=True,
                      text=True, timeout=300)
  assert ok.returncode == 0, ok.stderr[-3000:]
  assert "mean_reward_per_step" in ok.stdout
  result = json.loads(out.read_text())
  assert set(result["kpis"]["mjx"]) == set(KPIS) | {"command_speed"}  # reported only
  assert result["control_steps"] == 20 and result["num_envs"] == 3
  assert result["kpis"]["mjx"]["lin_vel_error"] > 0  # pointmass's kpi/vel_error
  assert result["kpis"]["mjx"]["nonfinite_steps"] == 0


# ------------------------------------------------------------------ Oli, reference


def _random_oli_policy(folder, overrides):
  """A random-weight Oli policy file (and its trainer) for the task config `overrides`."""
  config = train.load_config(str(ROOT / "experiments" / "velocity.py"),
                             {"smoke": True, "num_envs": 2, **overrides})
  trainer = make_trainer(config)
  rng = np.random.default_rng(0)
  params = jax.tree.map(lambda s: (0.1 * rng.standard_normal(s.shape)).astype(s.dtype),
                        policy.param_spec(trainer))
  return trainer, policy.write_policy(folder / policy.POLICY_FILE, trainer, params)


@pytest.fixture(scope="module")
def oli_run(tmp_path_factory):
  """The CLI on an untrained (random-weight) Oli policy: both physics, the reference at
  the MJX timestep and solver iterations, 2 envs x 10 control steps. The robot files'
  physics (dt 0.002, 10 / 20 iterations): both solvers converge there, so MJX and C agree
  to QPOS_TOL (at the default 4 / 8 they part by ~3e-3 in 10 steps)."""
  folder = tmp_path_factory.mktemp("oli")
  trainer, path = _random_oli_policy(folder, {
      "env.overrides.sim_dt": 0.002, "env.overrides.physics.iterations": 10,
      "env.overrides.physics.ls_iterations": 20})
  opt = trainer.env.mj_model.opt
  argv = ["--policy", str(path), "--physics", "both", "--num-envs", "2", "--seconds", "0.1",
          "--reference-dt", str(opt.timestep), "--reference-iterations", str(opt.iterations),
          "--reference-ls-iterations", str(opt.ls_iterations),
          "--out", str(folder / "kpis.json"), "--trajectories", str(folder / "traj.npz")]
  assert evaluate.main(argv) == 0
  return (trainer.env, json.loads((folder / "kpis.json").read_text()),
          dict(np.load(folder / "traj.npz")))


def test_oli_json_has_kpis_settings_and_verdicts(oli_run):
  env, result, _ = oli_run
  assert result["policy"]["env_name"] == OLI and result["control_steps"] == 10
  for kind in ("mjx", "reference"):
    assert set(result["kpis"][kind]) == set(KPIS) | {"command_speed"}
    assert result["kpis"][kind]["nonfinite_steps"] == 0
    assert result["physics"][kind]["dt"] == env.mj_model.opt.timestep
  assert result["physics"]["reference"]["engine"].startswith("MuJoCo C")
  assert result["physics"]["reference"]["steps_per_control"] == env.n_substeps
  assert set(result["comparison"]) == set(KPIS)
  assert all(row["verdict"] == "pass" for row in result["comparison"].values())
  assert result["verdict"] == "pass"
  assert all(row["diff_se"] is not None for row in result["comparison"].values())
  assert result["unresolved"] == [k for k, row in result["comparison"].items()
                                  if not row["resolved"]]


def test_reference_at_the_mjx_timestep_follows_the_mjx_trajectory(oli_run):
  _, _, traj = oli_run
  assert not traj["done_mjx"].any() and not traj["done_reference"].any()
  moved = np.abs(traj["qpos_mjx"][-1] - traj["qpos_mjx"][0]).max()
  assert moved > 100 * QPOS_TOL  # the policy moves the robot: the check is not vacuous
  gap = np.abs(traj["qpos_mjx"] - traj["qpos_reference"]).max()
  assert gap < QPOS_TOL


@pytest.mark.parametrize("dt, same", [(None, True), (0.001, False)])
def test_open_loop_replay_in_mujoco_c_separates_timesteps(oli_run, dt, same):
  """MJX's controls replayed in C from MJX's state after step 0: the env's dt matches
  MJX within QPOS_TOL; half the dt does not (so the tolerance can fail)."""
  env, _, traj = oli_run
  opt = env.mj_model.opt
  physics = evaluate.ReferencePhysics(dt or opt.timestep, int(opt.iterations),
                                      int(opt.ls_iterations))
  stepper = evaluate.ReferenceStepper(evaluate.reference_model(env.mj_model, physics),
                                      evaluate.reference_steps(physics, env.dt))
  qpos, qvel, ctrl = traj["qpos_mjx"], traj["qvel_mjx"], traj["ctrl_mjx"]
  q, v = qpos[0], qvel[0]
  t = np.full(q.shape[0], env.dt, np.float32)
  act, warm = np.zeros((q.shape[0], 0), np.float32), np.zeros_like(v)
  gaps = []
  for k in range(1, qpos.shape[0]):
    q, v, _, t = stepper(q, v, act, t, ctrl[k], warm)
    gaps.append(np.abs(q - qpos[k]).max())
  assert (max(gaps) < QPOS_TOL) == same, gaps


def test_reference_env_refuses_randomization():
  config = envs.default_config(OLI)
  assert config.domain_randomization.enabled
  with pytest.raises(ValueError, match="domain_randomization.enabled got True; allowed: False"):
    evaluate.ReferenceVelocityEnv(config)
  config.domain_randomization.enabled = False
  with pytest.raises(ValueError, match="--reference-dt got 0.003; allowed: ctrl_dt=0.01"):
    evaluate.ReferenceVelocityEnv(config, evaluate.ReferencePhysics(dt=0.003))


def test_reference_runs_the_nominal_physics_whatever_the_mjx_side_sets():
  name = "LimX-Oli-31dof-Velocity"
  lever = envs.default_config(name)
  lever.sim_dt, lever.physics.self_collisions, lever.physics.cone = 0.005, False, "elliptic"
  nominal = evaluate.nominal_physics(lever, envs.default_config(name))
  assert nominal.physics.self_collisions and nominal.physics.cone == "pyramidal"
  assert nominal.sim_dt == 0.005          # the reference sets its own timestep
  assert not lever.physics.self_collisions


def test_a_floor_pairs_only_policy_runs_against_the_nominal_reference(tmp_path):
  """The MJX side keeps the policy's structural lever (floor pairs only), the reference
  the nominal pairs: their mjx.Data differ in contact shapes, so each resets its own."""
  trainer, path = _random_oli_policy(tmp_path, {"env.overrides.physics.self_collisions": False})
  result = evaluate.evaluate(path, "both", 1, 0.02, progress=False)
  nominal_pairs = envs.make(OLI).mj_model.npair
  assert result["physics"]["mjx"]["contact_pairs"] == trainer.env.mj_model.npair < nominal_pairs
  assert result["physics"]["reference"]["contact_pairs"] == nominal_pairs
  for kind in ("mjx", "reference"):
    assert result["kpis"][kind]["nonfinite_steps"] == 0
  assert set(result["comparison"]) == set(KPIS)


def test_saved_configs_without_newer_keys_take_the_defaults():
  """Runs and policies written before a key existed still resume / load, and as they
  trained: float32 networks, whose default is bfloat16 now."""
  from pvp_jax import config as config_lib
  saved = json.loads(config_lib.default_config().to_json_best_effort())
  del saved["rollout_unroll"], saved["network"]["compute_dtype"], saved["network"]["matmul_align"]
  saved["num_envs"] = 7
  restored = config_lib.from_json(json.dumps(saved))
  assert restored.rollout_unroll == 1 and restored.network.compute_dtype == "float32"
  assert config_lib.default_config().network.compute_dtype == "bfloat16"
  assert restored.num_envs == 7 and isinstance(restored.network.policy_encoder, tuple)


def test_kpis_and_verdicts_on_hand_made_records():
  """Two envs x 4 steps at 0.5 s: env 0 falls at step 1 and runs on; env 1 never ends."""
  done = np.array([[0, 0], [1, 0], [0, 0], [0, 0]], np.float32)
  torque = np.full((4, 2), 2.0)
  torque[1, 0] = 9.0  # the reset pose's force at the done step: left out
  records = {"reward": np.full((4, 2), 0.5, np.float32), "done": done,
             "truncation": np.zeros((4, 2)), "action_nonfinite": np.zeros((4, 2), bool),
             "abs_torque": torque,
             "metrics": {"kpi/lin_vel_error": np.full((4, 2), 0.2),
                         "kpi/ang_vel_error": np.zeros((4, 2)), "termination/fall": done,
                         "termination/nonfinite": np.zeros((4, 2)),
                         "kpi/base_speed": np.full((4, 2), 0.1),
                         "kpi/command_speed": np.full((4, 2), 0.3)}}
  kpis = evaluate.compute_kpis(records, ctrl_dt=0.5)
  assert kpis["base_speed"] == pytest.approx(0.1)
  assert kpis["command_speed"] == pytest.approx(0.3)
  assert kpis["falls_per_env_minute"] == pytest.approx(1 / (2 * 4 * 0.5 / 60))
  assert kpis["mean_episode_length_s"] == pytest.approx(4.0 / 3)  # 3 episodes in 4 s
  assert kpis["mean_abs_torque"] == pytest.approx(2.0)
  assert (kpis["lin_vel_error"], kpis["nonfinite_steps"]) == (pytest.approx(0.2), 0.0)
  ref = dict(kpis, lin_vel_error=0.3, falls_per_env_minute=kpis["falls_per_env_minute"] + 10)
  rows = evaluate.compare(kpis, ref, evaluate.DEFAULT_TOLERANCES)
  assert rows["lin_vel_error"]["verdict"] == "fail"  # 0.1 m/s > max(0.05, 15% of 0.3)
  assert rows["falls_per_env_minute"]["verdict"] == "fail"
  assert rows["ang_vel_error"]["verdict"] == "pass" and rows["ang_vel_error"]["rel_diff"] is None


def test_settle_leaves_the_start_out_of_the_tracking_errors_only():
  """A held command 0.5 m/s forward reached after 2 of 10 steps; env 0 falls at step 5."""
  vel = np.zeros((10, 2, 3))
  vel[2:, :, 0] = 0.5
  done = np.zeros((10, 2))
  done[5, 0] = 1.0
  error = np.abs(vel[..., 0] - 0.5)
  records = {"reward": np.zeros((10, 2)), "done": done, "truncation": np.zeros((10, 2)),
             "action_nonfinite": np.zeros((10, 2), bool), "base_vel": vel,
             "command": np.broadcast_to([0.5, 0.0, 0.0], vel.shape),
             "metrics": {"kpi/lin_vel_error": error, "kpi/ang_vel_error": np.zeros((10, 2)),
                         "termination/fall": done}}
  whole, settled = (evaluate.compute_kpis(records, 0.1, s) for s in (0, 2))
  assert whole["lin_vel_error"] == pytest.approx(0.1)
  assert whole["forward_vel_error"] == pytest.approx(0.5 * 4 / 19)   # the done step left out
  assert settled["lin_vel_error"] == settled["forward_vel_error"] == 0.0
  assert settled["forward_vel"] == pytest.approx(0.5)
  assert settled["falls_per_env_minute"] == whole["falls_per_env_minute"] > 0


def test_mimic_success_counts_each_envs_first_episode():
  """Three envs x 8 steps, env i playing clip i: env 0 falls at every other step and
  completes its clip at the end, env 1 completes its clip at step 3, env 2's episode
  never ends. Counting episodes would give 2 of 6; each env's first episode gives 1 of 2."""
  fall = np.zeros((8, 3))
  fall[[1, 3, 5], 0] = 1.0
  completed = np.zeros((8, 3))
  completed[[7, 3], [0, 1]] = 1.0
  done = fall + completed
  shape = done.shape
  records = {"reward": np.zeros(shape), "done": done, "truncation": completed,
             "action_nonfinite": np.zeros(shape, bool),
             "metrics": {"termination/fall": fall, "kpi/clip_completed": completed,
                         **{k: np.full(shape, 0.1) for k in (
                             "kpi/joint_pos_error", "kpi/keypoint_error",
                             "kpi/keypoint_error_local", "kpi/feet_distance_error")}},
             "clip": np.broadcast_to(np.arange(3), shape)}
  kpis = evaluate.compute_kpis({k: v for k, v in records.items() if k != "clip"}, 0.1)
  assert kpis["success_rate"] == pytest.approx(0.5)
  per_clip = evaluate.per_clip_kpis(records, ("a", "b", "c", "unplayed"), 0.1)
  assert [per_clip[c]["success_rate"] for c in "abc"] == [0.0, 1.0, None]
  assert per_clip["b"]["seconds"] == pytest.approx(0.8)
  assert per_clip["unplayed"] == {"seconds": 0.0}


def _steady_records(lin_vel_error: np.ndarray) -> dict:
  """Records of envs that never end, with a per-step lin_vel_error [T, N]."""
  shape = lin_vel_error.shape
  return {"reward": np.full(shape, 0.5), "done": np.zeros(shape), "truncation": np.zeros(shape),
          "action_nonfinite": np.zeros(shape, bool), "abs_torque": np.full(shape, 2.0),
          "metrics": {"kpi/lin_vel_error": lin_vel_error, "kpi/ang_vel_error": np.zeros(shape),
                      "termination/fall": np.zeros(shape)}}


def test_paired_standard_errors_follow_the_per_env_differences():
  """For a KPI that is a mean over envs, the jackknife error of the paired difference is
  the sample std of the per-env differences / sqrt(N); the spread both runs share (a
  per-env offset) cancels; one env gives no error."""
  rng = np.random.default_rng(0)
  shared = rng.uniform(0.0, 1.0, size=(1, 8))           # per-env level, in both runs
  ref = shared + 0.01 * rng.standard_normal((50, 8))
  mjx = ref + 0.05 + 0.02 * rng.standard_normal((1, 8))  # per-env shift of the lever
  se = evaluate.paired_standard_errors(_steady_records(mjx), _steady_records(ref), 0.02)
  per_env = (mjx - ref).mean(axis=0)
  assert se["lin_vel_error"] == pytest.approx(per_env.std(ddof=1) / np.sqrt(8), rel=1e-9)
  assert se["lin_vel_error"] < 0.1 * shared.std()        # the shared spread cancels
  assert se["mean_abs_torque"] == 0.0 and se["falls_per_env_minute"] == 0.0
  one = evaluate.paired_standard_errors(_steady_records(mjx[:, :1]),
                                        _steady_records(ref[:, :1]), 0.02)
  assert set(one.values()) == {None}
  kpis, ref_kpis = (evaluate.compute_kpis(_steady_records(x), 0.02) for x in (mjx, ref))
  rows = evaluate.compare(kpis, ref_kpis, {"lin_vel_error": (0.0, 0.0),
                                           "mean_abs_torque": (1.0, 0.15)}, se)
  assert rows["lin_vel_error"]["diff_se"] == se["lin_vel_error"]
  assert rows["lin_vel_error"]["resolved"] is False    # a zero tolerance resolves nothing
  assert rows["mean_abs_torque"]["resolved"] is True


def test_the_result_goes_beside_a_runs_policy_and_nowhere_else(tmp_path):
  run = tmp_path / "run"
  run.mkdir()
  (run / train.CONFIG_FILE).write_text("{}")
  assert evaluate.default_out(run / "policy.msgpack") == run / evaluate.DEFAULT_OUT
  shipped = pathlib.Path("robots/oli/policies/velocity_pvp.msgpack")
  assert evaluate.default_out(shipped) == pathlib.Path(evaluate.DEFAULT_OUT)
