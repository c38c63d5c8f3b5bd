"""Export a policy file to ONNX, with a YAML sidecar in LimX's deploy convention.

    python -m pvp_jax.export --policy runs/x/policy.msgpack [--out policy.onnx]

writes policy.onnx and policy.yaml beside it. The ONNX graph is the deterministic actor
(`ActorCritic.policy_mean`): input `obs` [batch, N] float32, the env's proprioceptive
observation exactly as the robot's controller builds it (pvp_jax.deploy); output
`actions` [batch, A] float32. The observation normaliser is folded in (Sub, Div), and
PvP's zero slot is filled inside the graph: a slot of zeros adds nothing to the first
layer's product, so the graph keeps the first kernel's rows of the observation and
drops those of the slot. Layers are Gemm + Elu at float32 (a policy trained with
bfloat16 matmuls exports its float32 network). The export checks itself: onnxruntime on
random observations against the float32 JAX actor.

The sidecar holds what a deploy stack reads for the robot, under LimX's field names
(HumanoidRobotCfg: joint names in deploy order, kp, kd, default angles, action scales,
torque limits, decimation, observation scales, clip values, sizes, gait settings),
plus a `pvp_jax` section: env, control period, the observation's terms, the ONNX names,
the gait clock if the observation has it. docs/deploy.md describes the fields.

Why not a converter (jax2onnx): its graph of this MLP is as clean, but it pins an older
orbax-checkpoint than pvp_jax's and brings several unrelated packages; the graph here
is four node types (Sub, Div, Gemm, Elu) built with `onnx.helper`, and the parity check
guards it.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
from typing import Any, NamedTuple, Sequence

import numpy as np

OPSET = 17           # onnxruntime >= 1.12 runs it
IR_VERSION = 8       # the IR of opset 17: older runtimes on robots read it
INPUT_NAME, OUTPUT_NAME = "obs", "actions"
PARITY_ATOL = 1e-5   # onnxruntime vs the float32 JAX actor, relative to max(1, |action|)
# The PD loop period of the robot's deploy stack (the sidecar's decimation counts it):
# LimX runs Oli's walking controller's PD loop at 1 kHz.
PD_LOOP_DT = {"oli": 0.001}
# Our observation scale names -> LimX's (deploy_walk_param.yaml normalization.obs_scales)
OBS_SCALE_NAMES = {"base_lin_vel": "lin_vel", "base_ang_vel": "ang_vel",
                   "joint_pos": "dof_pos", "joint_vel": "dof_vel",
                   "projected_gravity": "projected_gravity", "velocity_commands": "commands"}


class Exported(NamedTuple):
  onnx_path: pathlib.Path
  sidecar_path: pathlib.Path
  max_abs_diff: float   # onnxruntime vs the float32 JAX actor on random observations


# ------------------------------------------------------------------------- graph


def _dense_layers(mlp_params: dict) -> list[tuple[np.ndarray, np.ndarray]]:
  """(kernel [in, out], bias [out]) of a networks.MLP's dense_0, dense_1, ..."""
  layers = mlp_params["params"]
  return [(np.asarray(layers[f"dense_{i}"]["kernel"], np.float32),
           np.asarray(layers[f"dense_{i}"]["bias"], np.float32)) for i in range(len(layers))]


def onnx_model(params: dict, obs_dim: int, metadata: dict[str, str] | None = None):
  """The ONNX ModelProto of a policy's deploy params (Policy.params: 'actor' and, with
  observation normalisation, 'obs_mean' / 'obs_std'), for observations of `obs_dim`
  values; input rows of the first kernel past obs_dim (PvP's zero slot) are dropped."""
  import onnx  # noqa: PLC0415
  from onnx import TensorProto, helper, numpy_helper  # noqa: PLC0415

  nodes, inits = [], []

  def const(name: str, value: np.ndarray) -> str:
    inits.append(numpy_helper.from_array(np.asarray(value, np.float32), name))
    return name

  x = INPUT_NAME
  if "obs_mean" in params:
    nodes.append(helper.make_node("Sub", [x, const("obs_mean", params["obs_mean"])],
                                  ["obs_centred"]))
    nodes.append(helper.make_node("Div", ["obs_centred", const("obs_std", params["obs_std"])],
                                  ["obs_normalized"]))
    x = "obs_normalized"
  actor = params["actor"]
  action_dim = None
  for part in ("policy_encoder", "policy_head"):   # policy_mean = head(encoder(x))
    layers = _dense_layers(actor[part])
    for i, (kernel, bias) in enumerate(layers):
      if part == "policy_encoder" and i == 0:
        kernel = kernel[:obs_dim]   # the zero slot's rows add nothing
      name = f"{part}.dense_{i}"
      last = part == "policy_head" and i == len(layers) - 1
      out = OUTPUT_NAME if last else f"{name}.out"
      nodes.append(helper.make_node("Gemm", [x, const(f"{name}.kernel", kernel),
                                             const(f"{name}.bias", bias)], [out], name=name))
      x = out
      if i < len(layers) - 1:   # ELU between a MLP's layers, none after its last
        nodes.append(helper.make_node("Elu", [x], [f"{name}.elu"], alpha=1.0))
        x = f"{name}.elu"
      action_dim = kernel.shape[1]
  graph = helper.make_graph(
      nodes, "pvp_jax_policy",
      [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", obs_dim])],
      [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", action_dim])],
      inits)
  model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                            producer_name="pvp_jax")
  model.ir_version = IR_VERSION
  helper.set_model_props(model, {k: str(v) for k, v in (metadata or {}).items()})
  onnx.checker.check_model(model, full_check=True)
  return model


# ----------------------------------------------------------------------- sidecar


def _floats(x) -> list[float]:
  return [float(v) for v in np.asarray(x).reshape(-1)]


def sidecar(config, env, onnx_name: str) -> dict[str, Any]:
  """The YAML sidecar of a policy trained with `config` on `env` (the module docstring,
  docs/deploy.md): the robot's deploy fields from its RobotSpec and the task config."""
  from pvp_jax.deploy import describe_observation  # noqa: PLC0415
  from pvp_jax.eval_env import ctrl_dt_of  # noqa: PLC0415

  layout = env.obs_layout["state"]
  task = env.config
  ctrl_dt = ctrl_dt_of(env)
  ours: dict[str, Any] = {
      "env_name": str(config.env.name), "algorithm": str(config.algorithm),
      "srl_method": str(config.srl.method), "control_dt": ctrl_dt,
      "onnx": {"file": onnx_name, "input": INPUT_NAME, "output": OUTPUT_NAME},
      "observation": {"size": int(layout.size),
                      "terms": [[n, int(s)] for n, s in layout.terms],
                      "description": describe_observation(layout.terms)},
  }
  out: dict[str, Any] = {}
  robot = task.get("robot") if hasattr(task, "get") else None
  if robot is not None:
    from envs.humanoid import robot_module  # noqa: PLC0415

    spec = robot_module(robot).SPEC
    frames = int(task.get("history_length", 1))
    gait_obs = bool(task.get("gait_obs", False))
    control: dict[str, Any] = {
        "action_scale": _floats(spec.action_scale), "user_torque_limit": _floats(spec.torque_limit),
        "kp": _floats(spec.kp), "kd": _floats(spec.kd),
        "default_angle": _floats(spec.default_joint_pos)}
    if robot in PD_LOOP_DT:
      control["decimation"] = int(round(ctrl_dt / PD_LOOP_DT[robot]))
    if "command" in task:   # velocity tasks: the command ranges it trained on
      c = task.command
      control.update(max_vx=max(abs(v) for v in c.lin_vel_x),
                     max_vy=max(abs(v) for v in c.lin_vel_y),
                     max_vz=max(abs(v) for v in c.ang_vel_yaw))
      ours["command_ranges"] = {"lin_vel_x": _floats(c.lin_vel_x),
                                "lin_vel_y": _floats(c.lin_vel_y),
                                "ang_vel_yaw": _floats(c.ang_vel_yaw)}
    frame = sum(s for n, s in layout.terms if n.endswith("@0")) or layout.size
    size = {"actions_size": int(env.action_size), "observations_size": int(frame),
            "obs_history_length": frames}
    if gait_obs:
      g = task.gait
      size.update(gait_freq=float(g.base_frequency), gait_offset=float(g.offset))
      ours["gait"] = {"base_frequency": float(g.base_frequency),
                      "frequency_per_vx": float(g.frequency_per_vx),
                      "offset": float(g.offset), "height": float(g.height)}
    out["HumanoidRobotCfg"] = {
        "policy_file": onnx_name, "joint_names": list(spec.joint_names), "control": control,
        "normalization": {
            "clip_scales": {"clip_observations": float(task.obs_clip),
                            "clip_actions": float(task.action_clip)},
            "obs_scales": {OBS_SCALE_NAMES.get(k, k): float(v)
                           for k, v in task.obs_scales.items()}},
        "size": size}
  out["pvp_jax"] = ours
  return out


# ------------------------------------------------------------------------ export


def float32_act(policy, env):
  """The policy's deterministic actor at float32 matmuls (what the ONNX graph computes);
  the policy's own `act` where it trained at float32."""
  from pvp_jax.training import make_trainer  # noqa: PLC0415

  if policy.config.network.compute_dtype == "float32":
    return policy.act
  config = policy.config.copy_and_resolve_references()
  config.network.compute_dtype = "float32"
  return make_trainer(config, env=env).policy_fn(policy.params)


def parity_observations(params: dict, obs_dim: int, count: int = 64, seed: int = 0
                        ) -> np.ndarray:
  """Random observations on the normaliser's scale (mean + 3 std x N(0, 1))."""
  rng = np.random.default_rng(seed)
  noise = 3.0 * rng.standard_normal((count, obs_dim))
  if "obs_mean" in params:
    noise = np.asarray(params["obs_mean"]) + np.asarray(params["obs_std"]) * noise
  return noise.astype(np.float32)


def export_policy(policy_path: str | os.PathLike, out: str | os.PathLike | None = None
                  ) -> Exported:
  """Writes the ONNX file (default: the policy file's name with .onnx) and its YAML
  sidecar (same name, .yaml); checks onnxruntime against the float32 JAX actor."""
  import envs  # noqa: PLC0415
  import jax  # noqa: PLC0415
  import yaml  # noqa: PLC0415
  from pvp_jax.deploy import describe_observation  # noqa: PLC0415
  from pvp_jax.eval_env import task_config  # noqa: PLC0415
  from pvp_jax.onnx_policy import load_onnx_policy  # noqa: PLC0415
  from pvp_jax.policy import PolicyError, load_policy, read_policy_file, stored_config  # noqa: PLC0415

  policy_path = pathlib.Path(policy_path)
  out = pathlib.Path(out) if out is not None else policy_path.with_suffix(".onnx")
  if out.suffix.lower() != ".onnx":
    raise PolicyError(f"--out {out}: allowed: a file name ending in .onnx")
  config = stored_config(read_policy_file(policy_path), policy_path)
  env = envs.make(config.env.name, config=task_config(
      config.env.name, config.env.overrides, {}, keep_randomization=True, keep_noise=True))
  policy = load_policy(policy_path, env=env)
  params = jax.tree.map(np.asarray, policy.params)
  metadata = {"pvp_jax_version": policy.metadata["pvp_jax_version"],
              "env_name": policy.env_name, "source": policy_path.name,
              "observation": describe_observation(env.obs_layout["state"].terms)}
  model = onnx_model(params, policy.proprio_dim, metadata)
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_bytes(model.SerializeToString())
  side = out.with_suffix(".yaml")
  side.write_text(yaml.safe_dump(sidecar(policy.config, env, out.name), sort_keys=False,
                                 default_flow_style=None, width=100))
  onnx_policy = load_onnx_policy(out, policy.proprio_dim, policy.action_dim)
  obs = parity_observations(params, policy.proprio_dim)
  expected = np.asarray(jax.jit(float32_act(policy, env))(obs))
  got = onnx_policy(obs)
  diff = float(np.max(np.abs(got - expected)))
  if not diff <= PARITY_ATOL * max(1.0, float(np.max(np.abs(expected)))):
    raise RuntimeError(f"export of {policy_path}: onnxruntime differs from the JAX actor by "
                       f"{diff:.3g} (allowed {PARITY_ATOL:g}); the graph does not follow "
                       "ActorCritic.policy_mean")
  return Exported(out, side, diff)


def main(argv: Sequence[str] | None = None) -> int:
  from pvp_jax.config import ConfigError  # noqa: PLC0415
  from pvp_jax.policy import PolicyError  # noqa: PLC0415
  from pvp_jax.train import exit_with_usage_error  # noqa: PLC0415

  parser = argparse.ArgumentParser(prog="python -m pvp_jax.export", description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--policy", required=True, type=pathlib.Path,
                      help="policy file (a training run writes <workdir>/policy.msgpack)")
  parser.add_argument("--out", type=pathlib.Path, default=None,
                      help="ONNX file to write (default: the policy file's name with .onnx); "
                           "the sidecar goes beside it with .yaml")
  args = parser.parse_args(argv)
  try:
    if not args.policy.is_file():
      raise PolicyError(f"--policy {args.policy}: no such file (a training run writes "
                        "<workdir>/policy.msgpack)")
    result = export_policy(args.policy, args.out)
  except (ConfigError, PolicyError) as e:
    exit_with_usage_error(parser.prog, e)
  print(f"[export] wrote {result.onnx_path} and {result.sidecar_path} (onnxruntime vs JAX: "
        f"max |diff| {result.max_abs_diff:.2g})")
  return 0


if __name__ == "__main__":
  sys.exit(main())
