"""The env an evaluation runs: the task config in evaluation mode, the time-out, held
commands, and the physics settings a result reports.

Evaluation mode: domain randomisation (incl. pushes) and observation noise are off
unless kept, then `--set env.overrides.KEY=VALUE` applies (and wins). A policy file's env
starts from the overrides it trained with; an ONNX policy's from the task's defaults.
"""

from __future__ import annotations

import copy
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import ml_collections
import mujoco

from pvp_jax.config import ConfigError

_EVAL_OFF = ("domain_randomization.enabled", "noise.enabled")  # eval-mode switches
COMMAND_SIZE = 3   # (v_x, v_y, yaw rate), base frame


def task_config(env_name: str, stored_overrides: Any, sets: dict[str, Any],
                keep_randomization: bool = False, keep_noise: bool = False
                ) -> ml_collections.ConfigDict:
  """The task config of `env_name` for evaluation: its defaults, `stored_overrides` (a
  policy's env.overrides; empty for an ONNX policy), randomisation and observation noise
  off (where the task has those switches), then `--set env.overrides.KEY=VALUE`."""
  import envs  # noqa: PLC0415
  from pvp_jax.train import set_dotted  # noqa: PLC0415

  try:
    cfg = envs.default_config(env_name)
  except KeyError as e:
    raise ConfigError(f"--env {env_name!r}: unknown task; allowed: one of "
                      f"{list(envs.registered())}") from e
  stored = stored_overrides or {}
  envs.apply_overrides(cfg, stored.to_dict() if hasattr(stored, "to_dict") else dict(stored),
                       where=env_name)
  for key, keep in zip(_EVAL_OFF, (keep_randomization, keep_noise)):
    if not keep and _has_key(cfg, key):
      set_dotted(cfg, key, False)
  prefix = "env.overrides."
  for key, value in sets.items():
    if key == "env.episode_length":  # the time-out, not a task key (episode_length_of)
      continue
    if not key.startswith(prefix) or len(key) == len(prefix):
      raise ConfigError(f"--set {key}={value!r}: allowed keys are env.overrides.<task key> "
                        "(the task config of the policy's env) and env.episode_length")
    try:
      set_dotted(cfg, key[len(prefix):], value)
    except ConfigError as e:
      raise ConfigError(f"--set {key}={value!r}: {e}") from e
  return cfg


def eval_env_config(config: ml_collections.ConfigDict, sets: dict[str, Any],
                    keep_randomization: bool = False, keep_noise: bool = False
                    ) -> ml_collections.ConfigDict:
  """`task_config` of a policy's training config: its env with the stored overrides."""
  return task_config(config.env.name, config.env.overrides, sets, keep_randomization,
                     keep_noise)


def _has_key(cfg: ml_collections.ConfigDict, dotted: str) -> bool:
  node = cfg
  for part in dotted.split("."):
    if not isinstance(node, ml_collections.ConfigDict) or part not in node:
      return False
    node = node[part]
  return True


def ctrl_dt_of(env) -> float:
  dt = getattr(env, "dt", None)
  if dt is None and hasattr(env, "config") and "dt" in env.config:
    dt = env.config.dt
  if not isinstance(dt, (int, float)) or dt <= 0:
    raise ValueError(f"env {type(env).__name__} has no control period (`dt`)")
  return float(dt)


def episode_length_of(length: Any, env, sets: dict[str, Any]) -> int:
  """The time-out in control steps: `--set env.episode_length`, else `length` (a policy
  config's env.episode_length); -1 takes the env's own `episode_length`."""
  length = sets.get("env.episode_length", length)
  if length == -1:
    length = getattr(env, "episode_length", None)
  if isinstance(length, bool) or not isinstance(length, int) or length < 1:
    raise ConfigError(f"env.episode_length got {length!r}; allowed: an integer >= 1, or -1 "
                      "when the env has an integer `episode_length`")
  return length


# ----------------------------------------------------------------- held commands


def check_commands(env, env_name: str, commands: Sequence[Sequence[float]]) -> None:
  """`--command` needs a task that draws velocity commands (vx, vy, yaw rate)."""
  sample = getattr(env, "sample_command", None)
  shape = None
  if callable(sample):
    shape = jax.eval_shape(sample, jax.random.PRNGKey(0)).shape
  if shape != (COMMAND_SIZE,):
    raise ConfigError(f"--command: the env {env_name!r} draws no (vx, vy, yaw rate) "
                      "velocity command; allowed for the velocity tasks only")


def hold_command(env, command: jax.Array):
  """A copy of a velocity env whose every command draw (at a reset and at each resample)
  returns `command` [3] (traceable: one compiled program serves every command), so an
  episode, and the one after a fall, runs at that command for the whole evaluation."""
  held = copy.copy(env)
  command = jnp.asarray(command, jnp.float32)
  held.sample_command = lambda key: command   # the task's draws go through this method
  return held


# ---------------------------------------------------------------------- reports


def physics_info(env, kind: str) -> dict[str, Any]:
  """The physics settings actually used, read from the models."""
  ctrl_dt = ctrl_dt_of(env)
  if kind == "reference":
    m = env.stepper.model
    return {"engine": f"MuJoCo C {mujoco.__version__} (mujoco.rollout)", "dt": m.opt.timestep,
            "steps_per_control": env.stepper.nstep, "iterations": int(m.opt.iterations),
            "ls_iterations": int(m.opt.ls_iterations),
            "cone": _cone_name(m), "contact_pairs": int(m.npair), "ctrl_dt": ctrl_dt}
  m = getattr(env, "mj_model", None)
  if m is None:
    return {"engine": f"{type(env).__name__} ({getattr(env, 'backend', 'jax')})",
            "ctrl_dt": ctrl_dt}
  from pvp_jax.training import physics_impl  # noqa: PLC0415
  return {"engine": f"MJX {physics_impl(env) or 'jax'}", "dt": m.opt.timestep,
          "steps_per_control": int(getattr(env, "n_substeps", round(ctrl_dt / m.opt.timestep))),
          "iterations": int(m.opt.iterations), "ls_iterations": int(m.opt.ls_iterations),
          "cone": _cone_name(m), "contact_pairs": int(m.npair), "ctrl_dt": ctrl_dt}


def _cone_name(m: mujoco.MjModel) -> str:
  return mujoco.mjtCone(m.opt.cone).name.removeprefix("mjCONE_").lower()
