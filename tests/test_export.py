"""Deployment: ONNX export and its sidecar (pvp_jax.export), the robot-side observation
builder (pvp_jax.deploy), ONNX policies in the evaluator (--onnx, --command, --video).

Two policies: a 2-iteration PPO + PvP run on PointMass at float32 (trained normaliser
and zero slot) for the exact checks, and an untrained Oli PPO + PvP policy (bfloat16
matmuls, as the Oli experiments train, and a normaliser that is not the identity) for
the robot's convention. Oli compiles cost most of this file, so one module fixture runs
the evaluator once on the exported Oli file (both physics, two held commands,
trajectories and a video) and the Oli tests read its output.
"""

from __future__ import annotations

import json
import pathlib
import re
import types

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import yaml

import envs
from pvp_jax import deploy, evaluate, export, policy, train
from pvp_jax.onnx_policy import load_onnx_policy
from pvp_jax.training import make_trainer
from robots.common import joint_dof_indices, joint_qpos_indices

ROOT = pathlib.Path(__file__).resolve().parents[1]
OLI, POINTMASS = "LimX-Oli-31dof-Velocity", "PointMass-Velocity"
COMMANDS = ((0.3, 0.0, 0.0), (0.0, -0.2, 0.5))
ATOL = 1e-5   # onnxruntime vs JAX at float32, for actions of size 1


def _cli_error(capsys, main, argv) -> str:
  """The one line a CLI prints on a user error (status 2)."""
  with pytest.raises(SystemExit) as e:
    main(argv)
  assert e.value.code == 2
  err = capsys.readouterr().err.strip()
  assert len(err.splitlines()) == 1, err
  return err


@pytest.fixture(scope="module")
def pointmass(tmp_path_factory):
  """A 2-iteration PPO + PvP PointMass run at float32 through `train.run`, exported."""
  workdir = tmp_path_factory.mktemp("pm")
  config = train.load_config(str(ROOT / "experiments" / "pointmass.py"), {
      "num_envs": 4, "num_steps": 4, "num_iterations": 2, "log.every": 1,
      "checkpoint.every": 2, "srl.method": "pvp", "normalize_observations": True,
      "network.compute_dtype": "float32",
      "network.policy_encoder": (32, 16), "network.value_encoder": (16,),
      "network.policy_head": (16,), "network.value_head": (16,),
      "srl.pvp.predictor_hidden": 16, "log.tensorboard": False})
  train.run(config, workdir, progress=False)
  path = workdir / policy.POLICY_FILE
  assert export.main(["--policy", str(path)]) == 0
  return path, path.with_suffix(".onnx")


@pytest.fixture(scope="module")
def oli(tmp_path_factory):
  """An untrained Oli PPO + PvP policy (smoke networks), exported, and the evaluator on
  the ONNX file: both physics, 2 envs x 0.2 s per held command, the env resampling its
  command every 5 steps (the held command must stay), trajectories and a video."""
  folder = tmp_path_factory.mktemp("oli")
  config = train.load_config(str(ROOT / "experiments" / "velocity.py"),
                             {"smoke": True, "num_envs": 2, "srl.method": "pvp",
                              "normalize_observations": True})
  trainer = make_trainer(config)
  assert trainer.pvp_slot_size > 0 and config.network.compute_dtype == "bfloat16"
  assert trainer.net.actor_dim == trainer.proprio_dim + 3   # PvP's base_lin_vel slot, by name
  rng = np.random.default_rng(0)
  params = jax.tree.map(lambda s: (0.1 * rng.standard_normal(s.shape)).astype(s.dtype),
                        policy.param_spec(trainer))
  params["obs_std"] = rng.uniform(0.5, 2.0, params["obs_std"].shape).astype(np.float32)
  path = policy.write_policy(folder / policy.POLICY_FILE, trainer, params)
  onnx_path = folder / "oli.onnx"
  assert export.main(["--policy", str(path), "--out", str(onnx_path)]) == 0
  argv = ["--onnx", str(onnx_path), "--env", OLI, "--physics", "both", "--num-envs", "2",
          "--seconds", "0.2", "--set", "env.overrides.command.resample_time=0.05",
          "--out", str(folder / "kpis.json"), "--trajectories", str(folder / "traj.npz"),
          "--video", str(folder / "eval.mp4")]
  for command in COMMANDS:
    argv += ["--command", ",".join(map(str, command))]
  assert evaluate.main(argv) == 0
  return types.SimpleNamespace(
      policy=path, onnx=onnx_path, sidecar=yaml.safe_load(onnx_path.with_suffix(".yaml").read_text()),
      result=json.loads((folder / "kpis.json").read_text()),
      traj=dict(np.load(folder / "traj.npz")), video=folder / "eval.mp4",
      env=trainer.env)


# ----------------------------------------------------------------------- export


def test_the_graph_is_the_actor_with_the_normaliser_and_without_the_slot(pointmass):
  path, onnx_path = pointmass
  import onnx
  model = onnx.load(onnx_path)
  loaded = policy.load_policy(path)
  (x,), (y,) = model.graph.input, model.graph.output
  shape = lambda v: [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim]  # noqa: E731
  assert (x.name, shape(x), y.name, shape(y)) == ("obs", ["batch", loaded.proprio_dim],
                                                  "actions", ["batch", 2])
  assert {n.op_type for n in model.graph.node} == {"Sub", "Div", "Gemm", "Elu"}
  kernels = {i.name: i.dims for i in model.graph.initializer}
  # the first layer takes the observation only: PvP's zero slot is folded away
  assert loaded.pvp_slot > 0 and list(kernels["policy_encoder.dense_0.kernel"]) == [
      loaded.proprio_dim, 32]


def test_onnx_equals_the_policy_on_random_and_env_observations(pointmass):
  path, onnx_path = pointmass
  loaded = policy.load_policy(path)
  ort = load_onnx_policy(onnx_path, loaded.proprio_dim, loaded.action_dim)
  params = jax.tree.map(np.asarray, loaded.params)
  random_obs = export.parity_observations(params, loaded.proprio_dim, count=256, seed=1)
  env = envs.make(POINTMASS)
  act = jax.jit(loaded.act)
  state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(3), 16))
  step = jax.jit(jax.vmap(env.step))
  env_obs = []
  for _ in range(20):
    env_obs.append(np.asarray(state.obs["state"]))
    state = step(state, act(state.obs["state"]))
  for obs in (random_obs, np.concatenate(env_obs)):
    np.testing.assert_allclose(ort(obs), np.asarray(act(obs)), rtol=0, atol=ATOL)
  # any leading shape, and a single observation
  np.testing.assert_allclose(ort(random_obs[:6].reshape(2, 3, -1)),
                             np.asarray(act(random_obs[:6])).reshape(2, 3, -1), atol=ATOL)


def test_a_bfloat16_policy_exports_its_float32_network(oli):
  """Oli's policy trained with bf16 matmuls: the graph equals the float32 actor to 1e-5
  on random and on the evaluator's observations, and the bf16 actor to its rounding."""
  loaded = policy.load_policy(oli.policy, env=oli.env)
  ort = load_onnx_policy(oli.onnx, loaded.proprio_dim, loaded.action_dim)
  f32 = jax.jit(export.float32_act(loaded, oli.env))
  params = jax.tree.map(np.asarray, loaded.params)
  real = np.concatenate([oli.traj[f"obs_{k}"].reshape(-1, 515) for k in ("mjx", "reference")])
  for obs in (export.parity_observations(params, loaded.proprio_dim, seed=2), real):
    expected = np.asarray(f32(obs))
    assert 0.1 < np.abs(expected).max() < 10   # actions of a size that tells layers apart
    np.testing.assert_allclose(ort(obs), expected, rtol=0, atol=ATOL * np.abs(expected).max())
  bf16 = np.asarray(jax.jit(loaded.act)(real))
  assert np.abs(bf16 - ort(real)).max() < 0.05 * np.abs(bf16).max()


def test_the_evaluator_feeds_onnx_the_env_observation(oli):
  """In the rollout, each step's action is onnxruntime's on the last observation."""
  loaded = policy.load_policy(oli.policy, env=oli.env)
  ort = load_onnx_policy(oli.onnx, loaded.proprio_dim, loaded.action_dim)
  for kind in ("mjx", "reference"):
    obs, action = oli.traj[f"obs_{kind}"], oli.traj[f"action_{kind}"]
    np.testing.assert_array_equal(action[1:], ort(obs[:-1]))


def test_the_sidecar_holds_the_robots_deploy_fields(oli, shared_dir):
  from robots.oli import SPEC, constants
  cfg, ours = oli.sidecar["HumanoidRobotCfg"], oli.sidecar["pvp_jax"]
  control, norm, size = cfg["control"], cfg["normalization"], cfg["size"]
  assert tuple(cfg["joint_names"]) == SPEC.joint_names and cfg["policy_file"] == "oli.onnx"
  for key, value in (("kp", SPEC.kp), ("kd", SPEC.kd), ("default_angle", SPEC.default_joint_pos),
                     ("action_scale", SPEC.action_scale), ("user_torque_limit", SPEC.torque_limit)):
    np.testing.assert_array_equal(control[key], value, err_msg=key)
  assert control["decimation"] == round(constants.POLICY_DT / 0.001) == 10
  assert norm["clip_scales"] == {"clip_observations": 100.0, "clip_actions": 100.0}
  assert {k: norm["obs_scales"][k] for k in ("ang_vel", "dof_pos", "dof_vel")} == {
      "ang_vel": 0.25, "dof_pos": 1.0, "dof_vel": 0.05}
  assert size == {"actions_size": 31, "observations_size": 102, "obs_history_length": 5,
                  "gait_freq": 0.8, "gait_offset": 0.5}
  assert ours["observation"]["size"] == 515 and ours["observation"]["terms"][-1] == ["gait", 5]
  assert ours["onnx"] == {"file": "oli.onnx", "input": "obs", "output": "actions"}
  # LimX's released convention: no gait term, 510 inputs, no gait fields
  plain = export.sidecar(policy.load_policy(oli.policy, env=oli.env).config,
                         envs.make(OLI, gait_obs=False), "plain.onnx")
  assert plain["pvp_jax"]["observation"]["size"] == 510 and "gait" not in plain["pvp_jax"]
  assert "gait_freq" not in plain["HumanoidRobotCfg"]["size"]
  # the numbers of LimX's own deploy file
  limx = yaml.safe_load((shared_dir / "robots" / "limx_oli_HU_D04_01" /
                         "deploy_walk_param.yaml").read_text())["HumanoidRobotCfg"]
  for key in ("kp", "kd", "default_angle", "action_scale", "user_torque_limit"):
    np.testing.assert_allclose(control[key], limx["control"][key], err_msg=key)
  assert control["decimation"] == limx["control"]["decimation"]
  assert {k: norm["obs_scales"][k] for k in ("ang_vel", "dof_pos", "dof_vel")} == {
      k: limx["normalization"]["obs_scales"][k] for k in ("ang_vel", "dof_pos", "dof_vel")}
  for key in ("actions_size", "observations_size", "obs_history_length"):
    assert size[key] == limx["size"][key], key


def test_the_deploy_builder_equals_the_env_observation(oli):
  """The robot's builder, from raw sensors (the IMU's orientation quaternion and gyro,
  joint encoders, the last action, the command) of each state of the reference run,
  gives the observation the env computed on that state; the history starts from the
  reset pose (standing still at the default angles)."""
  builder = deploy.VelocityObservation.from_sidecar(oli.onnx.with_suffix(".yaml"))
  import robots.oli as robot
  model = robot.load_model()
  data = mujoco.MjData(model)
  site = model.site(robot.SPEC.imu_site).id
  gyro = model.sensor_adr[model.sensor(robot.SPEC.gyro_sensor).id]
  qidx, didx = joint_qpos_indices(model, robot.SPEC), joint_dof_indices(model, robot.SPEC)

  def sensors(qpos, qvel):
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, data.site_xmat[site])
    return quat, data.sensordata[gyro:gyro + 3].copy(), data.qpos[qidx].copy(), data.qvel[didx].copy()

  stand = model.keyframe(robot.SPEC.stand_keyframe).qpos.copy()
  stand[qidx] = robot.SPEC.default_joint_pos
  obs, action = oli.traj["obs_reference"], oli.traj["action_reference"]
  qpos, qvel = oli.traj["qpos_reference"], oli.traj["qvel_reference"]
  assert not oli.traj["done_reference"].any()
  num_envs = oli.result["num_envs"]
  for env_index in range(obs.shape[1]):
    command = oli.traj["commands"][env_index // num_envs]
    builder.reset()
    builder(*sensors(stand, np.zeros(model.nv)), np.zeros(31), command)
    for t in range(obs.shape[0]):
      got = builder(*sensors(qpos[t, env_index], qvel[t, env_index]), action[t, env_index],
                    command)
      np.testing.assert_allclose(got, obs[t, env_index], rtol=0, atol=2e-5,
                                 err_msg=f"env {env_index}, step {t}")
  # the robot's PD targets are the env's
  a = action[-1, 0]
  np.testing.assert_allclose(builder.joint_targets(a),
                             np.asarray(oli.env.ctrl_from_action(jnp.asarray(a))), atol=1e-6)


def test_a_mimic_policy_exports_with_the_mimic_observation(tmp_path):
  """One frame of the mimic observation, the reference term last; no velocity fields."""
  config = train.load_config(str(ROOT / "experiments" / "mimic.py"), {
      "smoke": True, "num_envs": 2, "network.compute_dtype": "float32",
      "env.overrides.motions": str(ROOT / "robots" / "oli" / "motions" / "walk.npz")})
  trainer = make_trainer(config)
  rng = np.random.default_rng(0)
  params = jax.tree.map(lambda s: (0.1 * rng.standard_normal(s.shape)).astype(s.dtype),
                        policy.param_spec(trainer))
  path = policy.write_policy(tmp_path / policy.POLICY_FILE, trainer, params)
  exported = export.export_policy(path)
  size = trainer.env.obs_layout["state"].size
  assert load_onnx_policy(exported.onnx_path, size, 31).obs_dim == size
  sidecar = yaml.safe_load(exported.sidecar_path.read_text())
  ours, cfg = sidecar["pvp_jax"], sidecar["HumanoidRobotCfg"]
  assert ours["observation"]["terms"][-1] == ["reference", 2 * 31 + 7]
  assert cfg["size"] == {"actions_size": 31, "observations_size": size, "obs_history_length": 1}
  assert "max_vx" not in cfg["control"] and "gait" not in ours and "commands" not in (
      cfg["normalization"]["obs_scales"])
  assert exported.max_abs_diff <= export.PARITY_ATOL


# --------------------------------------------------------------------- evaluator


def test_an_exported_policy_runs_in_the_evaluator_on_both_physics(oli):
  result = oli.result
  assert result["policy"]["format"] == "onnx" and result["policy"]["proprio_dim"] == 515
  kpis = tuple(k for k in evaluate.DEFAULT_TOLERANCES if k not in evaluate.MIMIC_KPIS)
  for kind in ("mjx", "reference"):
    assert set(kpis) | set(evaluate.ACHIEVED) <= set(result["kpis"][kind])
    assert result["kpis"][kind]["nonfinite_steps"] == 0
  assert result["physics"]["reference"]["engine"].startswith("MuJoCo C")
  assert set(result["comparison"]) == set(kpis) and result["verdict"] in ("pass", "fail")
  assert [c["command"] for c in result["commands"]] == [list(c) for c in COMMANDS]
  for entry in result["commands"]:
    for kind in ("mjx", "reference"):
      k = entry["kpis"][kind]
      assert set(kpis) <= set(k) and k["forward_vel_error"] >= 0
      # an untrained policy stands: its errors are the command's components
      assert k["forward_vel_error"] == pytest.approx(abs(entry["command"][0]), abs=0.1)
      assert k["lateral_vel_error"] == pytest.approx(abs(entry["command"][1]), abs=0.1)
    assert set(entry["comparison"]) == set(kpis)
  # the held command: the env resamples every 5 steps, and every observation shows it
  layout = oli.env.obs_layout["state"]
  shown = oli.traj["obs_reference"][..., layout.slice("velocity_commands@0")]
  held = np.repeat(oli.traj["commands"], result["num_envs"], axis=0)
  np.testing.assert_allclose(shown, np.broadcast_to(held, shown.shape), atol=1e-6)
  table = evaluate.format_table(result)
  assert "command vx +0.3 m/s" in table and "lateral_vel_error" in table


def test_policy_and_onnx_give_the_same_kpis(pointmass):
  path, onnx_path = pointmass
  kw = dict(physics="mjx", num_envs=3, seconds=1.0, progress=False)
  from_policy = evaluate.evaluate(path, **kw)
  from_onnx = evaluate.evaluate(None, onnx_path=onnx_path, env_name=POINTMASS, **kw)
  assert from_onnx["episode_length"] == from_policy["episode_length"]
  a, b = from_policy["kpis"]["mjx"], from_onnx["kpis"]["mjx"]
  assert set(a) == set(b) and a["lin_vel_error"] > 0
  for key in a:
    assert b[key] == pytest.approx(a[key], rel=1e-4, abs=1e-6), key


def _onnx(path, inputs, outputs, nodes, inits=()):
  import onnx
  from onnx import TensorProto, helper
  info = lambda n, s: helper.make_tensor_value_info(n, TensorProto.FLOAT, s)  # noqa: E731
  graph = helper.make_graph(nodes, "g", [info(n, s) for n, s in inputs],
                            [info(n, s) for n, s in outputs], list(inits))
  model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
  model.ir_version = 8
  onnx.save(model, path)
  return str(path)


def test_bad_onnx_files_are_refused_saying_what_the_env_expects(pointmass, tmp_path, capsys):
  from onnx import helper, numpy_helper
  _, good = pointmass
  run = ["--env", POINTMASS, "--physics", "mjx", "--num-envs", "1", "--seconds", "0.1"]
  w = lambda name, rows, cols: numpy_helper.from_array(np.zeros((rows, cols), np.float32), name)  # noqa: E731
  small = _onnx(tmp_path / "small.onnx", [("x", ["b", 12])], [("y", ["b", 2])],
                [helper.make_node("MatMul", ["x", "w"], ["y"])], [w("w", 12, 2)])
  two = _onnx(tmp_path / "two.onnx", [("x", ["b", 30]), ("h", ["b", 2])], [("y", ["b", 2])],
              [helper.make_node("MatMul", ["x", "w"], ["m"]), helper.make_node("Add", ["m", "h"], ["y"])],
              [w("w", 30, 2)])
  wide = _onnx(tmp_path / "wide.onnx", [("x", [1, 30])], [("y", [1, 3])],
               [helper.make_node("MatMul", ["x", "w"], ["y"])], [w("w", 30, 3)])
  junk = tmp_path / "junk.onnx"
  junk.write_bytes(b"not a model")
  expects = r"env 'PointMass-Velocity' expects 30 values: position 10, velocity_commands 10"
  cases = [(small, r"small.onnx: input 'x' takes 12 values per observation; the env expects "
                   r"30; " + expects),
           (two, r"two.onnx has 2 inputs \('x' \[None, 30\], 'h' \[None, 2\]\).*allowed: one "
                 r"float32 input \[batch, 30\].*" + expects),
           (wide, r"wide.onnx: output 'y' has the shape \[1, 3\].*2 actions"),
           (str(junk), r"junk.onnx is unreadable"),
           (str(tmp_path / "none.onnx"), r"--onnx .*none.onnx: no such file")]
  for path, message in cases:
    line = _cli_error(capsys, evaluate.main, ["--onnx", path, *run])
    assert re.search(message, line), line
  # a fixed batch of 1 that fits runs (one chunk per env)
  fixed = _onnx(tmp_path / "fixed.onnx", [("x", [1, 30])], [("y", [1, 2])],
                [helper.make_node("MatMul", ["x", "w"], ["y"])], [w("w", 30, 2)])
  policy_1 = load_onnx_policy(fixed, 30, 2)
  assert policy_1.batch == 1 and policy_1(np.ones((5, 30), np.float32)).shape == (5, 2)
  for argv, message in [
      (["--onnx", good, "--physics", "mjx"], r"--onnx .*: needs --env NAME"),
      (["--onnx", good, "--env", "Nope"], r"--env 'Nope': unknown task; allowed: one of"),
      (["--policy", good.with_suffix(".msgpack"), "--env", POINTMASS], r"--env .* with --policy"),
      (["--onnx", good, *run, "--command", "0.3,0"], r"--command '0.3,0': expected VX,VY,WZ"),
      (["--onnx", good, *run, "--video", tmp_path / "v.mp4"], r"--video: the env "
                                                            r"'PointMass-Velocity' has no MuJoCo"),
      (["--onnx", good, *run, "--video", tmp_path / "v.gif"], r"v.gif.* must end in .mp4"),
      (["--onnx", good, *run, "--command", "0.3,0,0"], r"--command: the env 'PointMass-Velocity' "
                                                      r"draws no \(vx, vy, yaw rate\)")]:
    line = _cli_error(capsys, evaluate.main, [str(a) for a in argv])
    assert re.search(message, line), line


def test_export_cli_refuses_bad_paths(pointmass, tmp_path, capsys):
  path, _ = pointmass
  line = _cli_error(capsys, export.main, ["--policy", str(tmp_path / "none.msgpack")])
  assert "none.msgpack: no such file" in line
  line = _cli_error(capsys, export.main, ["--policy", str(path), "--out", str(tmp_path / "p.txt")])
  assert "p.txt: allowed: a file name ending in .onnx" in line


def test_the_video_is_written_and_readable(oli):
  import imageio_ffmpeg
  frames = imageio_ffmpeg.read_frames(str(oli.video))
  meta = next(frames)
  images = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3)
            for f in frames]
  # 0.2 s at 30 fps for each of the two commands, the robot (not a blank frame) in each
  assert meta["size"] == (480, 360) and len(images) == 2 * 6
  assert all(image[60:].std() > 10 for image in images)
  assert oli.result["video"] == {"path": str(oli.video), "physics": "reference", "env": 0}


@pytest.mark.parametrize("robot, env_name", [("oli", OLI), ("g1", "Unitree-G1-29dof-Velocity")])
def test_a_shipped_policy_is_its_msgpack_exported_today(tmp_path, robot, env_name):
  """robots/<robot>/policies: the msgpack loads into today's env, and exporting it again
  gives the shipped ONNX graph and sidecar byte for byte (a change to the observation, the
  export or the sidecar that would strand the shipped files fails here)."""
  shipped = ROOT / "robots" / robot / "policies" / "velocity_pvp.msgpack"
  exported = export.export_policy(shipped, tmp_path / "velocity_pvp.onnx")
  assert exported.onnx_path.read_bytes() == shipped.with_suffix(".onnx").read_bytes()
  assert exported.sidecar_path.read_text() == shipped.with_suffix(".yaml").read_text()
  assert policy.load_policy(shipped).env_name == env_name
