"""Evaluate a policy in MJX and in a MuJoCo C reference, and compare KPIs.

    python -m pvp_jax.evaluate (--policy runs/x/policy.msgpack | --onnx policy.onnx --env NAME)
        [--physics mjx|reference|both] [--num-envs 32] [--seconds 10]
        [--command VX,VY,WZ ...] [--set env.overrides.sim_dt=0.005 ...]
        [--reference-dt 0.001] [--reference-iterations 100] [--reference-ls-iterations 50]
        [--tolerance lin_vel_error=0.05,0.15 ...] [--out kpis.json] [--trajectories q.npz]
        [--video out.mp4]

Why: a physics speed lever (dt 0.005 instead of 0.002, fewer solver iterations, ...) is
only kept if the same trained policy behaves the same in a 1 kHz MuJoCo reference. Both
physics run the same env logic (observations, rewards, commands, terminations, Brax
episode + auto-reset wrappers) from the same reset keys, so the commands are identical;
only the env's `simulate`, the physics of one control step, differs:

- mjx: the env as built from the policy's config plus `--set` (its own sim_dt, solver;
  for a pure-JAX task such as PointMass-Velocity, its own dynamics).
- reference: the task with `ReferencePhysicsEnv`'s `simulate` (pvp_jax/reference_physics.py),
  which hands the batch to MuJoCo C through `jax.pure_callback` (`mujoco.rollout`,
  multithreaded), on the task's nominal model (its default `physics` section: all
  contact pairs, the default cone; `--set` physics levers apply to the MJX side only)
  with timestep `--reference-dt` and MuJoCo's default solver iterations (100 / 50).

The policy: a pvp_jax policy file (`--policy`: its env and the overrides it trained
with), or any ONNX policy (`--onnx` with `--env`: one float32 input, the env's
observation [batch, N], one float32 output, the action [batch, A]; docs/deploy.md) on
the task's defaults, run by onnxruntime on the host.

Evaluation mode: domain randomisation (incl. pushes) and observation noise are off
unless `--keep-randomization` / `--keep-noise` (the reference takes the nominal model
only, so it refuses randomisation). Every env starts at a reset and runs
`round(seconds / ctrl_dt)` control steps with the deterministic policy; a fall or time-
out resets the env (auto-reset), and evaluation goes on. `--command VX,VY,WZ` holds that
command for the whole run (every draw of a velocity task returns it: no resampling), one
run per command, each with its own KPI table, the top table pooling them all.

KPIs and verdicts: pvp_jax/kpis.py (below).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import os
import pathlib
import sys
import time
from typing import Any, Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from brax import math as brax_math

from envs.humanoid import HumanoidEnv
from pvp_jax import kpis as kpis_lib
from pvp_jax.config import ConfigError
from pvp_jax.eval_env import (check_commands, ctrl_dt_of, episode_length_of,
                              eval_env_config, hold_command, physics_info, task_config)
from pvp_jax.eval_report import format_table, json_ready
from pvp_jax.kpis import (ACHIEVED, COMMAND_KPIS, DEFAULT_TOLERANCES, KPI_RECORD_KEYS,
                          KPI_UNITS, MIMIC_KPIS, compare, compute_kpis,
                          paired_standard_errors, per_clip_kpis)
from pvp_jax.reference_physics import (ReferencePhysics, ReferencePhysicsEnv,
                                       ReferenceStepper, ReferenceVelocityEnv,
                                       check_reference, nominal_physics,
                                       reference_env_class, reference_model,
                                       reference_steps)

__all__ = ["ACHIEVED", "COMMAND_KPIS", "DEFAULT_TOLERANCES", "KPI_UNITS", "MIMIC_KPIS",
           "PHYSICS", "ReferencePhysics", "ReferencePhysicsEnv", "ReferenceStepper",
           "ReferenceVelocityEnv", "check_reference", "compare", "compute_kpis",
           "eval_env_config", "evaluate", "format_table", "main", "nominal_physics",
           "paired_standard_errors", "per_clip_kpis", "reference_env_class",
           "reference_model", "reference_steps", "rollout", "task_config"]

PHYSICS = ("mjx", "reference", "both")
DEFAULT_OUT = "evaluation.json"
TRAJECTORY_FIELDS = ("qpos", "qvel", "ctrl")  # of the mjx.Data after each control step
# --trajectories also holds the policy's input after each step ('obs') and the action
# of the step ('action'), and 'done'.
RECORDED = TRAJECTORY_FIELDS + ("obs", "action")


# ----------------------------------------------------------------------- subject


class Subject(NamedTuple):
  """What an evaluation runs: the env (evaluation config), the deterministic policy
  (jittable, obs['state'] [N, D] -> actions [N, A]), the result's 'policy' entry and
  the time-out it would have without --set env.episode_length (None: no time-out)."""

  env: Any
  act: Callable[[jax.Array], jax.Array]
  info: dict[str, Any]
  episode_length: int | None
  task_defaults: Any   # the task's default config (the reference's nominal physics)


def policy_subject(policy_path, sets, keep_randomization, keep_noise) -> Subject:
  import envs  # noqa: PLC0415
  from pvp_jax.policy import load_policy, read_policy_file, stored_config  # noqa: PLC0415

  payload = read_policy_file(policy_path)
  config = stored_config(payload, policy_path)
  env = envs.make(config.env.name,
                  config=eval_env_config(config, sets, keep_randomization, keep_noise))
  sizes = env.observation_size
  if int(np.prod(sizes["state"])) != int(payload["proprio_dim"]) or (
      int(env.action_size) != int(payload["action_dim"])):
    given = " ".join(f"--set {k}={v!r}" for k, v in sets.items()) or "no --set"
    raise ConfigError(f"the evaluation env ({given}) has proprio dim "
                      f"{int(np.prod(sizes['state']))} and {env.action_size} actions; the "
                      f"policy {policy_path} takes {payload['proprio_dim']} and gives "
                      f"{payload['action_dim']}")
  policy = load_policy(policy_path, env=env)
  info = {"path": str(policy_path), "format": "pvp_jax.policy", "env_name": config.env.name,
          "algorithm": policy.config.algorithm, "srl_method": policy.config.srl.method,
          **{k: payload[k] for k in ("pvp_jax_version", "seed", "proprio_dim", "action_dim")}}
  return Subject(env, policy.act, info, episode_length_of(config.env.episode_length, env, sets),
                 envs.default_config(config.env.name))


def expected_observation(env, env_name: str) -> str:
  """What an ONNX policy's input must be for `env`, in one line."""
  from pvp_jax.deploy import describe_observation  # noqa: PLC0415

  layout = env.obs_layout["state"]
  text = f"env {env_name!r} expects {describe_observation(layout.terms)}"
  if "gait_obs" in env.config:
    with_gait = "gait" in layout.names
    text += (f" (--set env.overrides.gait_obs={not with_gait} "
             f"{'drops' if with_gait else 'adds'} the gait term)")
  return text


def onnx_subject(onnx_path, env_name, sets, keep_randomization, keep_noise) -> Subject:
  import envs  # noqa: PLC0415
  from pvp_jax.onnx_policy import load_onnx_policy  # noqa: PLC0415

  env = envs.make(env_name, config=task_config(env_name, {}, sets, keep_randomization,
                                               keep_noise))
  obs_dim = int(np.prod(env.observation_size["state"]))
  policy = load_onnx_policy(onnx_path, obs_dim, int(env.action_size),
                            expected_observation(env, env_name))
  info = {"path": str(onnx_path), "format": "onnx", "env_name": env_name,
          "input": policy.input_name, "output": policy.output_name,
          "proprio_dim": obs_dim, "action_dim": int(env.action_size), "batch": policy.batch}
  length = sets.get("env.episode_length", getattr(env, "episode_length", None))
  length = episode_length_of(length, env, sets) if length is not None else None
  return Subject(env, policy.jax_act, info, length, envs.default_config(env_name))


# ----------------------------------------------------------------------- rollout


def base_velocity(data) -> jax.Array:
  """[N, 3]: the base's (v_x, v_y) in its own frame and its yaw rate, from a free-joint
  base's qpos / qvel (the env's kpi/lin_vel_error and ang_vel_error measure the same)."""
  v = jax.vmap(brax_math.inv_rotate)(data.qvel[:, 0:3], data.qpos[:, 3:7])
  return jnp.concatenate([v[:, :2], data.qvel[:, 5:6]], axis=-1)


def rollout(wrapped_env, act, num_steps: int, state, record_trajectories: bool = False,
            held_command: jax.Array | None = None,
            extra: Callable[[Any], dict] | None = None) -> dict:
  """`num_steps` control steps of the deterministic policy on the wrapped (vmapped,
  auto-reset) env; per-step records with leaves [T, N, ...]. With `held_command` also
  the base's velocity and the command (kpis.KPI_RECORD_KEYS); `extra(state)` adds
  records of its own. Pure; jit it."""

  def step(state, _):
    action = act(state.obs["state"])
    nxt = wrapped_env.step(state, action)
    rec = {"reward": nxt.reward, "done": nxt.done, "truncation": nxt.info["truncation"],
           "metrics": nxt.metrics,
           "action_nonfinite": ~jnp.all(jnp.isfinite(action), axis=-1)}
    force = getattr(nxt.pipeline_state, "actuator_force", None)
    if force is not None:
      rec["abs_torque"] = jnp.abs(force).mean(axis=-1)
    if "clip" in nxt.info:   # motion imitation: the clip each env plays
      rec["clip"] = nxt.info["clip"]
    if held_command is not None:
      rec["base_vel"] = base_velocity(nxt.pipeline_state)
      rec["command"] = jnp.broadcast_to(held_command, rec["base_vel"].shape)
    if record_trajectories:
      rec.update({k: getattr(nxt.pipeline_state, k) for k in TRAJECTORY_FIELDS})
      rec.update(obs=nxt.obs["state"], action=action)
    if extra is not None:
      rec.update(extra(nxt))
    return nxt, rec

  _, records = jax.lax.scan(step, state, None, length=num_steps)
  return records


def reference_motion_qpos(env) -> Callable[[Any], dict]:
  """For a motion-imitation env: `extra` records of the reference motion's qpos [N, nq]
  at each step (the ghost of a video)."""
  from envs.humanoid import robot_module  # noqa: PLC0415
  from robots.common import joint_qpos_indices  # noqa: PLC0415

  joints = jnp.asarray(joint_qpos_indices(env.mj_model, robot_module(env.config.robot).SPEC))
  template = jnp.asarray(env.mj_model.qpos0, jnp.float32)

  def qpos(ref):
    return (template.at[0:3].set(ref["root_pos"]).at[3:7].set(ref["root_quat"])
            .at[joints].set(ref["joint_pos"]))
  return lambda state: {"ghost_qpos": jax.vmap(lambda i: qpos(env.reference(i)))(
      {k: state.info[k] for k in ("clip", "frame", "yaw")})}


def _program(env, act, episode_length: int, num_envs: int, seed: int, num_steps: int,
             held: bool, record_trajectories: bool, ghost: bool):
  """(command [3], reset keys [N]) -> records of one run; jit it. With `held` the env
  draws no command but `command` (one compiled program for every command)."""
  from pvp_jax.training import wrap_env  # noqa: PLC0415

  clip_lengths = getattr(env, "clip_lengths", None)

  def run(command, keys):
    e = hold_command(env, command) if held else env
    wrapped = wrap_env(e, episode_length, num_envs, seed)
    state = wrapped.reset(keys)
    if clip_lengths:   # motion imitation: env i plays clip i mod C from its first frame
      state.info["assigned_clip"] = jnp.arange(num_envs, dtype=jnp.int32) % len(clip_lengths)
    return rollout(wrapped, act, num_steps, state, record_trajectories,
                   held_command=command if held else None,
                   extra=reference_motion_qpos(env) if ghost else None)
  return run


def _compile_all(lowered: dict[str, Any]) -> dict[str, tuple[Any, float]]:
  """XLA compiles of the physics sides, in parallel threads (XLA releases the GIL):
  {kind: (compiled, seconds)}."""
  def compile_one(item):
    t0 = time.perf_counter()
    return item[0], (item[1].compile(), time.perf_counter() - t0)
  with concurrent.futures.ThreadPoolExecutor(max_workers=len(lowered)) as pool:
    return dict(pool.map(compile_one, lowered.items()))


def _pool(runs: Sequence[dict]) -> dict:
  """Records of several runs as one run of all their envs (env axis 1)."""
  if len(runs) == 1:
    return runs[0]
  keys = [k for k in KPI_RECORD_KEYS if k in runs[0]]
  return jax.tree.map(lambda *xs: np.concatenate(xs, axis=1), *[{k: r[k] for k in keys}
                                                                 for r in runs])


# ---------------------------------------------------------------------- evaluate


def evaluate(policy_path: str | os.PathLike | None, physics: str = "both", num_envs: int = 32,
             seconds: float = 10.0, sets: dict[str, Any] | None = None,
             reference: ReferencePhysics = ReferencePhysics(),
             keep_randomization: bool = False, keep_noise: bool = False, seed: int = 0,
             tolerances: dict[str, tuple[float, float]] | None = None,
             record_trajectories: bool = False, progress: bool = True,
             onnx_path: str | os.PathLike | None = None, env_name: str | None = None,
             commands: Sequence[Sequence[float]] | None = None,
             video: str | os.PathLike | None = None,
             settle_seconds: float = 0.0) -> dict[str, Any]:
  """Runs the policy (a policy file, or `onnx_path` in env `env_name`) in the requested
  physics; returns the JSON-able result (plus 'trajectories' {physics: {field: [T, N,
  ...]}} numpy arrays with `record_trajectories`, the envs of each command side by side).
  `commands`: held commands (vx, vy, yaw rate), one run each; `video`: an mp4 of env 0
  of each run, on the reference side when it runs; `settle_seconds`: the velocity
  tracking KPIs leave out the run's first seconds."""
  import envs  # noqa: PLC0415

  check_run_args(physics, num_envs, seconds)
  sets = dict(sets or {})
  tolerances = {**DEFAULT_TOLERANCES, **(tolerances or {})}
  if (policy_path is None) == (onnx_path is None):
    raise ConfigError("evaluate: give a policy file (--policy) or an ONNX file (--onnx), "
                      "not both or neither")
  if onnx_path is not None:
    if not env_name:
      raise ConfigError(f"--onnx {onnx_path}: needs --env NAME, the task it runs in; "
                        f"allowed: one of {list(envs.registered())}")
    subject = onnx_subject(onnx_path, env_name, sets, keep_randomization, keep_noise)
  else:
    subject = policy_subject(policy_path, sets, keep_randomization, keep_noise)
  env, name = subject.env, subject.info["env_name"]
  kinds = ("mjx", "reference") if physics == "both" else (physics,)
  if "reference" in kinds and not isinstance(env, HumanoidEnv):
    raise ConfigError(f"--physics {physics}: the policy's env {name!r} has no "
                      "MuJoCo physics to replace (needs a humanoid task, envs/humanoid.py); "
                      "allowed for it: --physics mjx")
  for flag, asked in (("--video", video is not None), ("--trajectories", record_trajectories)):
    if asked and not isinstance(env, HumanoidEnv):
      raise ConfigError(f"{flag}: the env {name!r} has no MuJoCo state to record or render; "
                        "allowed for the humanoid tasks (envs/humanoid.py)")
  held = commands is not None and len(commands) > 0
  if held:
    check_commands(env, name, commands)
  ctrl_dt = ctrl_dt_of(env)
  num_steps = int(round(seconds / ctrl_dt))
  if num_steps < 1:
    raise ConfigError(f"--seconds got {seconds}; allowed: at least one control step "
                      f"(ctrl_dt={ctrl_dt} s)")
  settle_steps = int(round(settle_seconds / ctrl_dt))
  if not 0 <= settle_steps < num_steps:
    raise ConfigError(f"--settle got {settle_seconds}; allowed: 0 <= settle < --seconds "
                      f"({seconds})")
  episode_length = subject.episode_length or num_steps + 1   # None: no time-out in the window
  clip_lengths = getattr(env, "clip_lengths", None)
  if clip_lengths and "env.episode_length" not in sets:
    episode_length = max(episode_length, max(clip_lengths))   # every clip can end
  video_kind = "reference" if "reference" in kinds else "mjx"
  if video is not None:
    from envs.motions import render  # noqa: PLC0415
    from pvp_jax import eval_video  # noqa: PLC0415
    eval_video.check_video_path(video)
    render.gl_backend()   # a machine that cannot render fails before the runs, not after
  envs_by_kind = {"mjx": env}
  if "reference" in kinds:
    envs_by_kind["reference"] = reference_env_class(type(env))(
        nominal_physics(env.config, subject.task_defaults), reference)

  # The envs share reset code, config and keys, so their initial states (and every
  # command after them) are identical. Each kind resets with its own model: a structural
  # lever on the MJX side (floor pairs only) gives its mjx.Data other contact shapes.
  keys = jax.random.split(jax.random.PRNGKey(seed), num_envs)
  run_commands = [np.asarray(c, np.float32) for c in commands] if held else [np.zeros(3, np.float32)]
  result: dict[str, Any] = {
      "policy": subject.info,
      "num_envs": num_envs, "seconds": num_steps * ctrl_dt, "control_steps": num_steps,
      "settle_s": settle_steps * ctrl_dt,
      "seed": seed, "env_overrides": sets, "randomization": bool(keep_randomization),
      "observation_noise": bool(keep_noise), "episode_length": episode_length,
      "physics": {}, "kpis": {}, "timing_s": {}}
  if progress:
    print(f"[evaluate] compiling {', '.join(kinds)}: {num_envs} envs x {num_steps} steps"
          + (f" x {len(run_commands)} commands" if held else ""), file=sys.stderr, flush=True)
  record = record_trajectories or video is not None
  lowered = {}
  for kind in kinds:
    program = _program(envs_by_kind[kind], subject.act, episode_length, num_envs, seed,
                       num_steps, held, record,
                       ghost=video is not None and kind == video_kind and bool(clip_lengths))
    lowered[kind] = jax.jit(program).lower(jnp.asarray(run_commands[0]), keys)
  compiled = _compile_all(lowered)
  runs: dict[str, list[dict]] = {}
  for kind in kinds:
    fn, compile_s = compiled[kind]
    t0 = time.perf_counter()
    runs[kind] = [jax.device_get(fn(jnp.asarray(c), keys)) for c in run_commands]
    result["timing_s"][kind] = {"compile": compile_s, "run": time.perf_counter() - t0}
    result["physics"][kind] = physics_info(envs_by_kind[kind], kind)
  pooled = {kind: _pool(r) for kind, r in runs.items()}
  result.update(_kpi_block(pooled, kinds, ctrl_dt, tolerances, settle_steps))
  if clip_lengths:
    result["per_clip"] = {kind: per_clip_kpis(runs[kind][0], env.clip_names, ctrl_dt)
                          for kind in kinds}
  if held:
    result["commands"] = [
        {"command": [float(v) for v in c],
         **_kpi_block({k: runs[k][i] for k in kinds}, kinds, ctrl_dt, tolerances,
                      settle_steps)}
        for i, c in enumerate(commands)]
  if record_trajectories:
    result["trajectories"] = {
        kind: {f: np.concatenate([np.asarray(r[f]) for r in rs], axis=1)
               for f in RECORDED + ("done",)} for kind, rs in runs.items()}
    if held:
      result["trajectories"]["commands"] = np.stack(run_commands)
  if video is not None:
    _write_video(video, env, runs[video_kind], run_commands if held else None, ctrl_dt,
                 f"{name} ({video_kind})")
    result["video"] = {"path": str(video), "physics": video_kind, "env": 0}
  return result


def _kpi_block(records: dict[str, dict], kinds: Sequence[str], ctrl_dt: float,
               tolerances, settle_steps: int) -> dict[str, Any]:
  """{'kpis': {kind: ...}} and, for both physics, the comparison and verdict."""
  out: dict[str, Any] = {"kpis": {k: compute_kpis(records[k], ctrl_dt, settle_steps)
                                  for k in kinds}}
  if len(kinds) == 2:
    standard_errors = paired_standard_errors(records["mjx"], records["reference"], ctrl_dt,
                                             settle_steps)
    out["comparison"] = compare(out["kpis"]["mjx"], out["kpis"]["reference"], tolerances,
                                standard_errors)
    out["verdict"], out["unresolved"] = kpis_lib.verdict(out["comparison"])
  return out


def _write_video(path, env, runs: list[dict], commands, ctrl_dt: float, title: str) -> None:
  from pvp_jax import eval_video  # noqa: PLC0415

  segments = [eval_video.Segment(
      qpos=np.asarray(r["qpos"])[:, 0], qvel=np.asarray(r["qvel"])[:, 0], title=title,
      command=None if commands is None else commands[i],
      ghost_qpos=np.asarray(r["ghost_qpos"])[:, 0] if "ghost_qpos" in r else None)
      for i, r in enumerate(runs)]
  eval_video.render_segments(env.mj_model, segments, ctrl_dt, path)


def check_run_args(physics: str, num_envs: int, seconds: float) -> None:
  if physics not in PHYSICS:
    raise ConfigError(f"--physics got {physics!r}; allowed: one of {list(PHYSICS)}")
  if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
    raise ConfigError(f"--num-envs got {num_envs!r}; allowed: an integer >= 1")
  if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
    raise ConfigError(f"--seconds got {seconds!r}; allowed: a number > 0")


# ---------------------------------------------------------------------------- CLI


def parse_tolerances(entries: Sequence[str]) -> dict[str, tuple[float, float]]:
  """'KPI=ABS,REL' entries -> {kpi: (abs, rel)}."""
  out = {}
  for entry in entries:
    key, sep, value = entry.partition("=")
    parts = value.split(",")
    if not sep or key not in DEFAULT_TOLERANCES or len(parts) != 2:
      raise ConfigError(f"--tolerance {entry!r}: expected KPI=ABS,REL with KPI one of "
                        f"{list(DEFAULT_TOLERANCES)}, e.g. lin_vel_error=0.05,0.15")
    try:
      tol = (float(parts[0]), float(parts[1]))
    except ValueError as e:
      raise ConfigError(f"--tolerance {entry!r}: ABS and REL must be numbers") from e
    if min(tol) < 0 or not all(math.isfinite(t) for t in tol):
      raise ConfigError(f"--tolerance {entry!r}: allowed ABS, REL finite numbers >= 0")
    out[key] = tol
  return out


def parse_commands(entries: Sequence[str]) -> list[tuple[float, float, float]]:
  """'VX,VY,WZ' entries -> [(vx, vy, wz)]."""
  out = []
  for entry in entries:
    try:
      values = tuple(float(v) for v in entry.split(","))
    except ValueError:
      values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
      raise ConfigError(f"--command {entry!r}: expected VX,VY,WZ (m/s, m/s, rad/s; base "
                        "frame), three finite numbers, e.g. 0.3,0,0")
    out.append(values)
  return out


def build_parser() -> argparse.ArgumentParser:
  p = argparse.ArgumentParser(prog="python -m pvp_jax.evaluate", description=__doc__,
                              epilog=kpis_lib.__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  source = p.add_mutually_exclusive_group(required=True)
  source.add_argument("--policy", type=pathlib.Path,
                      help="policy file (a training run writes <workdir>/policy.msgpack)")
  source.add_argument("--onnx", type=pathlib.Path,
                      help="ONNX policy: one float32 input [batch, N], the env's observation "
                           "(docs/deploy.md), one float32 output [batch, A]; needs --env")
  p.add_argument("--env", default=None, metavar="NAME",
                 help="the task an --onnx policy runs in, e.g. LimX-Oli-31dof-Velocity "
                      "(a policy file names its own)")
  p.add_argument("--physics", default="both", choices=PHYSICS)
  p.add_argument("--num-envs", type=int, default=32)
  p.add_argument("--seconds", type=float, default=10.0, help="simulated time per env")
  p.add_argument("--settle", type=float, default=0.0, metavar="SECONDS",
                 help="leave the first SECONDS out of the velocity tracking KPIs (the "
                 "time a policy takes from rest to a held command)")
  p.add_argument("--command", action="append", default=[], metavar="VX,VY,WZ",
                 help="hold this command (m/s, m/s, rad/s; base frame) for the whole run, "
                      "no resampling; repeatable: one run and one KPI table per command")
  p.add_argument("--set", action="append", default=[], metavar="env.overrides.KEY=VALUE",
                 help="task config override for the evaluation, e.g. "
                      "env.overrides.sim_dt=0.005; repeatable. physics.* and sim_dt act on "
                      "the MJX side (the reference runs the nominal physics at its own "
                      "timestep and iterations), other task keys on both; or "
                      "env.episode_length=STEPS (the time-out; an --onnx run has none but "
                      "the env's own)")
  p.add_argument("--reference-dt", type=float, default=ReferencePhysics.dt)
  p.add_argument("--reference-iterations", type=int, default=ReferencePhysics.iterations)
  p.add_argument("--reference-ls-iterations", type=int,
                 default=ReferencePhysics.ls_iterations)
  p.add_argument("--keep-randomization", action="store_true",
                 help="keep the policy's domain randomisation (mjx physics only)")
  p.add_argument("--keep-noise", action="store_true", help="keep observation noise")
  p.add_argument("--seed", type=int, default=0, help="reset/command keys (same in every physics)")
  p.add_argument("--tolerance", action="append", default=[], metavar="KPI=ABS,REL",
                 help=f"pass if |mjx - ref| <= max(ABS, REL*|ref|); defaults: "
                      f"{ {k: list(v) for k, v in DEFAULT_TOLERANCES.items()} }")
  p.add_argument("--out", type=pathlib.Path, default=None,
                 help=f"JSON result (default: {DEFAULT_OUT} in the policy's run folder, "
                      "else in the working directory)")
  p.add_argument("--trajectories", type=pathlib.Path, default=None,
                 help="also write <field>_<physics> arrays [T, N, ...] to this .npz: qpos, "
                      "qvel after each control step, the ctrl held during it, obs (the "
                      "policy input after the step), action, done (an env that is done "
                      "shows its reset state); with --command the envs of each command "
                      "side by side and 'commands' [C, 3]")
  p.add_argument("--video", type=pathlib.Path, default=None, metavar="OUT.mp4",
                 help="render env 0 of each run (the reference side when it runs) to this "
                      "mp4, headless (EGL or OSMesa), the command or the reference motion "
                      "drawn over it")
  p.add_argument("--strict", action="store_true", help="exit 1 when a verdict fails")
  return p


def default_out(source: pathlib.Path) -> pathlib.Path:
  """Beside a run's policy (its folder holds the run's config), so the result stays with
  the run; a shipped or downloaded policy's folder is left as it is."""
  from pvp_jax.train import CONFIG_FILE  # noqa: PLC0415

  if (source.parent / CONFIG_FILE).exists():
    return source.parent / DEFAULT_OUT
  return pathlib.Path(DEFAULT_OUT)


def main(argv: Sequence[str] | None = None) -> int:
  from envs.motions import MotionError  # noqa: PLC0415
  from pvp_jax.policy import PolicyError  # noqa: PLC0415
  from pvp_jax.sweep import parse_assignment, parse_value  # noqa: PLC0415
  from pvp_jax.train import exit_with_usage_error  # noqa: PLC0415

  parser = build_parser()
  args = parser.parse_args(argv)
  try:
    sets = {}
    for entry in args.set:
      key, value = parse_assignment(entry, "--set")
      sets[key] = parse_value(value)
    tolerances = parse_tolerances(args.tolerance)
    commands = parse_commands(args.command)
    reference = ReferencePhysics(args.reference_dt, args.reference_iterations,
                                 args.reference_ls_iterations)
    check_run_args(args.physics, args.num_envs, args.seconds)
    source = args.policy or args.onnx
    if args.policy is not None and not args.policy.is_file():
      raise ConfigError(f"--policy {args.policy}: no such file (a training run writes "
                        "<workdir>/policy.msgpack)")
    if args.onnx is not None and not args.onnx.is_file():
      raise ConfigError(f"--onnx {args.onnx}: no such file (python -m pvp_jax.export "
                        "writes one from a policy file)")
    if args.policy is not None and args.env is not None:
      raise ConfigError(f"--env {args.env} with --policy: a policy file names its env; "
                        "allowed with --onnx only")
    if args.video is not None:   # a bad file name fails before any env is built
      from pvp_jax import eval_video  # noqa: PLC0415
      eval_video.check_video_path(args.video)
    if args.physics != "mjx" and args.keep_randomization:
      raise ConfigError(f"--keep-randomization with --physics {args.physics}: the MuJoCo C "
                        "reference runs the nominal model; allowed with --physics mjx only")
    result = evaluate(args.policy, args.physics, args.num_envs, args.seconds, sets, reference,
                      args.keep_randomization, args.keep_noise, args.seed, tolerances,
                      record_trajectories=args.trajectories is not None,
                      onnx_path=args.onnx, env_name=args.env, commands=commands,
                      video=args.video, settle_seconds=args.settle)
  except (ConfigError, PolicyError, MotionError) as e:
    exit_with_usage_error(parser.prog, e)
  trajectories = result.pop("trajectories", None)
  out = args.out or default_out(source)
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(json_ready(result), indent=2, allow_nan=False) + "\n")
  if trajectories is not None:
    args.trajectories.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"commands": trajectories.pop("commands")} if "commands" in trajectories else {}
    arrays.update({f"{field}_{kind}": value for kind, rec in trajectories.items()
                   for field, value in rec.items()})
    np.savez_compressed(args.trajectories, **arrays)
  print(format_table(result))
  print(f"[evaluate] wrote {out}" + (f" and {args.video}" if args.video else ""))
  verdicts = [result.get("verdict")] + [c.get("verdict") for c in result.get("commands", [])]
  if args.strict and "fail" in verdicts:
    return 1
  return 0


if __name__ == "__main__":
  sys.exit(main())
