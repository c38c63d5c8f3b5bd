"""Evaluate an exported policy in MJX and in a MuJoCo C reference, and compare KPIs.

    python -m pvp_jax.evaluate --policy runs/x/policy.msgpack [--physics mjx|reference|both]
        [--num-envs 32] [--seconds 10] [--set env.overrides.sim_dt=0.005 ...]
        [--reference-dt 0.001] [--reference-iterations 100] [--reference-ls-iterations 50]
        [--tolerance lin_vel_error=0.05,0.15 ...] [--out kpis.json] [--trajectories q.npz]

Why: a physics speed lever (dt 0.005 instead of 0.002, fewer solver iterations, ...) is
only kept if the same trained policy behaves the same in a 1 kHz MuJoCo reference. Both
physics run the same env logic (observations, rewards, commands, terminations, Brax
episode + auto-reset wrappers) from the same reset keys, so the commands are identical;
only the env's `simulate`, the physics of one control step, differs:

- mjx: the env as built from the policy's config plus `--set` (its own sim_dt, solver;
  for a pure-JAX task such as PointMass-Velocity, its own dynamics).
- reference: the task with `ReferencePhysicsEnv`'s `simulate`, which hands the batch to MuJoCo C through
  `jax.pure_callback` (`mujoco.rollout`, multithreaded), on the task's nominal model (its
  default `physics` section: all contact pairs, the default cone; `--set` physics levers
  apply to the MJX side only) with timestep `--reference-dt` and MuJoCo's default solver
  iterations (100 / 50).

Evaluation mode: domain randomisation (incl. pushes) and observation noise are off
unless `--keep-randomization` / `--keep-noise` (the reference takes the nominal model
only, so it refuses randomisation). Every env starts at a reset and runs
`round(seconds / ctrl_dt)` control steps with the deterministic policy; a fall or time-
out resets the env (auto-reset), and evaluation goes on.

KPIs, per physics (means over all envs and control steps unless said otherwise):
  lin_vel_error          m/s    |v_xy - cmd_xy| of the base, body frame (env metric
                                kpi/lin_vel_error)
  ang_vel_error          rad/s  |yaw rate - cmd| (kpi/ang_vel_error)
  base_speed             m/s    |v_xy| of the base, body frame (kpi/base_speed): near 0
                                for a policy that stands; next to command_speed (the
                                mean |cmd_xy|, the same on both sides, reported only)
                                for one that follows its commands
  (motion imitation only)
  success_rate           -      mimic: episodes that reach their clip's end / episodes
                                that ended (clip ends and terminations)
  joint_pos_error        rad    mimic: mean |q - q_ref| (kpi/joint_pos_error)
  keypoint_error_mm      mm     mimic: mean keypoint distance from the reference, world
                                frame (kpi/keypoint_error); _local_mm: relative to the pelvis
  feet_distance_error_mm mm     mimic: |d - d_ref| of the distance between the feet
  falls_per_env_minute   1/min  falls (termination/fall; for envs without it,
                                terminations that are not time-outs) / (envs x minutes)
  mean_episode_length_s  s      steps / episodes, counting every episode that ended in
                                the window and the one still running at its end (so it
                                is at most --seconds)
  mean_reward_per_step   -      the env reward (its weights, incl. ctrl_dt scaling)
  mean_abs_torque        N m    mean |actuator force| over actuators (steps that did not
                                end an episode; None without MJX data)
  nonfinite_steps        count  env steps with a non-finite physics state
                                (termination/nonfinite, incl. a MuJoCo C divergence), action
                                or reward
With `both`, each KPI gets mjx - reference, the relative difference and a verdict: pass
when |mjx - reference| <= max(abs_tol, rel_tol * |reference|) (`--tolerance`). Each
difference also gets its standard error over envs (jackknife, envs paired: both physics
start every env from the same state with the same commands); a KPI whose tolerance is
under two standard errors is listed as not resolved: with that many envs the check
could not tell a difference of the tolerance's size from noise (run more envs).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import json
import math
import os
import pathlib
import sys
import time
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import ml_collections
import mujoco
import numpy as np
from mujoco import mjx
from mujoco import rollout as mj_rollout

from envs.humanoid import HumanoidEnv
from envs.velocity import VelocityEnv
from pvp_jax.config import ConfigError

PHYSICS = ("mjx", "reference", "both")
# (absolute, relative) tolerance of each KPI: pass if |mjx - ref| <= max(abs, rel*|ref|).
DEFAULT_TOLERANCES = {
    "lin_vel_error": (0.05, 0.15),
    "ang_vel_error": (0.05, 0.15),
    "base_speed": (0.05, 0.15),
    "success_rate": (0.1, 0.15),
    "joint_pos_error": (0.02, 0.15),
    "keypoint_error_mm": (10.0, 0.15),
    "keypoint_error_local_mm": (10.0, 0.15),
    "feet_distance_error_mm": (10.0, 0.15),
    "falls_per_env_minute": (0.5, 0.25),
    "mean_episode_length_s": (1.0, 0.15),
    "mean_reward_per_step": (1e-3, 0.15),
    "mean_abs_torque": (1.0, 0.15),
    "nonfinite_steps": (0.0, 0.0),
}
MIMIC_KPIS = ("success_rate", "joint_pos_error", "keypoint_error_mm",
              "keypoint_error_local_mm", "feet_distance_error_mm")  # motion imitation only
KPI_UNITS = {"lin_vel_error": "m/s", "ang_vel_error": "rad/s", "base_speed": "m/s",
             "success_rate": "", "joint_pos_error": "rad", "keypoint_error_mm": "mm",
             "keypoint_error_local_mm": "mm", "feet_distance_error_mm": "mm",
             "falls_per_env_minute": "1/min",
             "mean_episode_length_s": "s", "mean_reward_per_step": "", "mean_abs_torque": "N m",
             "nonfinite_steps": "count"}
DEFAULT_OUT = "evaluation.json"
TRAJECTORY_FIELDS = ("qpos", "qvel", "ctrl")  # of the mjx.Data after each control step
_EVAL_OFF = ("domain_randomization.enabled", "noise.enabled")  # eval-mode switches


# --------------------------------------------------------------------- reference


@dataclasses.dataclass(frozen=True)
class ReferencePhysics:
  """Settings of the MuJoCo C reference (MuJoCo's default solver iterations)."""

  dt: float = 0.001
  iterations: int = 100
  ls_iterations: int = 50


def reference_model(mj_model: mujoco.MjModel, physics: ReferencePhysics) -> mujoco.MjModel:
  """A copy of the (nominal) env's MjModel at the reference dt and solver iterations."""
  model = copy.deepcopy(mj_model)
  model.opt.timestep = physics.dt
  model.opt.iterations = physics.iterations
  model.opt.ls_iterations = physics.ls_iterations
  return model


def _state_slices(model: mujoco.MjModel, spec: int) -> dict[int, slice]:
  """Where each component of a `spec` state vector lies (components in bit order)."""
  out, offset = {}, 0
  for i in range(mujoco.mjtState.mjNSTATE.value):
    bit = 1 << i
    if spec & bit:
      size = mujoco.mj_stateSize(model, bit)
      out[bit] = slice(offset, offset + size)
      offset += size
  return out


class ReferenceStepper:
  """Host side of the reference: `nstep` MuJoCo C steps with ctrl held, for a batch.

  A function of its inputs only: the MjData are scratch space (`mujoco.rollout` sets the
  full physics state and the warmstart of every rollout)."""

  def __init__(self, model: mujoco.MjModel, nstep: int, nthread: int | None = None):
    self.model, self.nstep = model, int(nstep)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    self.nthread = max(1, nthread or cores or 1)
    self._datas = [mujoco.MjData(model) for _ in range(self.nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    self._template = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, mujoco.MjData(model), self._template, spec)
    self._slices = _state_slices(model, spec)

  def __call__(self, qpos, qvel, act, time_, ctrl, warmstart):
    """Arrays with any leading batch shape; returns (qpos, qvel, act, time) float32 of
    the same shapes. A rollout MuJoCo stopped on a warning (divergence: it resets the
    data) comes back as NaN, so the env counts and resets it as non-finite."""
    m, S = self.model, mujoco.mjtState
    shapes = [np.shape(x) for x in (qpos, qvel, act, time_)]
    batch = int(np.prod(shapes[3]))  # time: one per env
    flat = lambda x, n: np.asarray(x, np.float64).reshape(batch, n)  # noqa: E731
    qpos, qvel, act = flat(qpos, m.nq), flat(qvel, m.nv), flat(act, m.na)
    t0 = np.asarray(time_, np.float64).reshape(batch)
    state = np.tile(self._template, (batch, 1))
    state[:, self._slices[S.mjSTATE_TIME.value]] = t0[:, None]
    state[:, self._slices[S.mjSTATE_QPOS.value]] = qpos
    state[:, self._slices[S.mjSTATE_QVEL.value]] = qvel
    state[:, self._slices[S.mjSTATE_ACT.value]] = act
    control = flat(ctrl, m.nu)[:, None, :]
    nthread = min(self.nthread, batch)
    out, _ = mj_rollout.rollout(m, self._datas[:nthread], state, control, nstep=self.nstep,
                                initial_warmstart=flat(warmstart, m.nv),
                                persistent_pool=nthread > 1)
    final = out[:, -1]
    t1 = final[:, self._slices[S.mjSTATE_TIME.value]][:, 0]
    stopped = np.abs(t1 - (t0 + self.nstep * m.opt.timestep)) > 0.5 * m.opt.timestep
    final = np.where(stopped[:, None], np.nan, final)
    parts = [final[:, self._slices[b.value]] for b in
             (S.mjSTATE_QPOS, S.mjSTATE_QVEL, S.mjSTATE_ACT)] + [t1]
    return tuple(p.astype(np.float32).reshape(s) for p, s in zip(parts, shapes))


class ReferencePhysicsEnv:
  """A humanoid task (a HumanoidEnv subclass comes after it in the bases; see
  `reference_env_class`) with the physics of each control step run by MuJoCo C.

  `simulate` sends (qpos, qvel, act, time, ctrl, warmstart) of the whole batch to
  `ReferenceStepper` through one `jax.pure_callback` (vmap_method 'broadcast_all'), sets
  the result on the mjx.Data and calls `mjx.forward`, so every derived quantity the
  observation and rewards read (xpos, xmat, site_xmat, sensordata, actuator_force) is
  consistent with it; the next reference step warm-starts from that forward's qacc.
  Known difference to the MJX env: after mjx.step the derived quantities are those of
  the start of the last substep, after forward those of the end (one substep: 1 ms at
  1 kHz, negligible). Domain randomisation must be off: the C model is the nominal one.
  """

  def __init__(self, config: ml_collections.ConfigDict,
               reference: ReferencePhysics = ReferencePhysics(), nthread: int | None = None):
    dr = config.domain_randomization.enabled
    if dr:
      raise ConfigError("reference physics: env key domain_randomization.enabled got True; "
                        "allowed: False (the MuJoCo C reference runs the nominal model; "
                        "--keep-randomization works with --physics mjx only)")
    check_reference(reference, float(config.ctrl_dt))
    super().__init__(config)
    self.reference_physics = reference
    self.stepper = ReferenceStepper(reference_model(self.mj_model, reference),
                                     reference_steps(reference, float(config.ctrl_dt)),
                                     nthread)

  def simulate(self, data: mjx.Data) -> mjx.Data:
    args = [x[None] for x in (data.qpos, data.qvel, data.act, data.time, data.ctrl,
                              data.qacc_warmstart)]
    shapes = tuple(jax.ShapeDtypeStruct(x.shape, x.dtype) for x in args[:4])
    qpos, qvel, act, time_ = jax.pure_callback(self.stepper, shapes, *args,
                                               vmap_method="broadcast_all")
    data = data.replace(qpos=qpos[0], qvel=qvel[0], act=act[0], time=time_[0])
    data = mjx.forward(self.sys, data)
    return data.replace(qacc_warmstart=data.qacc)


@functools.lru_cache(maxsize=None)
def reference_env_class(task_class: type) -> type:
  """`task_class` (a HumanoidEnv task) with the MuJoCo C reference physics."""
  if not issubclass(task_class, HumanoidEnv):
    raise ConfigError(f"reference physics: {task_class.__name__} is not a humanoid task "
                      "(envs/humanoid.py); allowed for it: --physics mjx")
  return type(f"Reference{task_class.__name__}", (ReferencePhysicsEnv, task_class),
              {"__module__": __name__})


ReferenceVelocityEnv = reference_env_class(VelocityEnv)


def nominal_physics(eval_cfg: ml_collections.ConfigDict,
                    task_defaults: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
  """The evaluation task config with the task's default `physics` section: the reference
  keeps the nominal contact pairs and cone, so a structural lever (feet-only contacts,
  elliptic cone) on the MJX side is checked against the nominal model, not copied into
  it. sim_dt stays (the reference sets its own timestep and iterations)."""
  cfg = ml_collections.ConfigDict(eval_cfg.to_dict())
  cfg.physics = ml_collections.ConfigDict(task_defaults.physics.to_dict())
  return cfg


def reference_steps(reference: ReferencePhysics, ctrl_dt: float) -> int:
  return int(round(ctrl_dt / reference.dt))


def check_reference(reference: ReferencePhysics, ctrl_dt: float) -> None:
  """Names the flag, the value and what is allowed."""
  if not (isinstance(reference.dt, (int, float)) and reference.dt > 0):
    raise ConfigError(f"--reference-dt got {reference.dt!r}; allowed: a number > 0")
  ratio = ctrl_dt / reference.dt
  if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
    raise ConfigError(f"--reference-dt got {reference.dt!r}; allowed: ctrl_dt={ctrl_dt} "
                      f"divided by a positive integer (e.g. {ctrl_dt / 10:g}, {ctrl_dt / 5:g})")
  for flag, value in (("--reference-iterations", reference.iterations),
                      ("--reference-ls-iterations", reference.ls_iterations)):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
      raise ConfigError(f"{flag} got {value!r}; allowed: an integer >= 1")


# -------------------------------------------------------------------- envs


def eval_env_config(config: ml_collections.ConfigDict, sets: dict[str, Any],
                    keep_randomization: bool = False, keep_noise: bool = False
                    ) -> ml_collections.ConfigDict:
  """The task config of the policy's env for evaluation: the stored env.overrides,
  randomisation and observation noise off (where the task has those switches), then
  `--set env.overrides.KEY=VALUE` (which wins)."""
  import envs  # noqa: PLC0415
  from pvp_jax.train import set_dotted  # noqa: PLC0415

  cfg = envs.default_config(config.env.name)
  stored = config.env.overrides
  envs.apply_overrides(cfg, stored.to_dict() if hasattr(stored, "to_dict") else dict(stored),
                       where=config.env.name)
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


def episode_length_of(config: ml_collections.ConfigDict, env, sets: dict[str, Any]) -> int:
  length = sets.get("env.episode_length", config.env.episode_length)
  if length == -1:
    length = getattr(env, "episode_length", None)
  if isinstance(length, bool) or not isinstance(length, int) or length < 1:
    raise ConfigError(f"env.episode_length got {length!r}; allowed: an integer >= 1, or -1 "
                      "when the env has an integer `episode_length`")
  return length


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


# ----------------------------------------------------------------------- rollout


def rollout(wrapped_env, act, num_steps: int, state, record_trajectories: bool = False) -> dict:
  """`num_steps` control steps of the deterministic policy on the wrapped (vmapped,
  auto-reset) env; per-step records with leaves [T, N, ...]. Pure; jit it."""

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
    if record_trajectories:
      rec.update({k: getattr(nxt.pipeline_state, k) for k in TRAJECTORY_FIELDS})
    return nxt, rec

  _, records = jax.lax.scan(step, state, None, length=num_steps)
  return records


def compute_kpis(records: dict, ctrl_dt: float) -> dict[str, float | None]:
  """The KPIs of the module docstring from `rollout` records (numpy)."""
  reward = np.asarray(records["reward"], np.float64)
  num_steps, num_envs = reward.shape
  metrics = {k: np.asarray(v, np.float64) for k, v in records["metrics"].items()}
  done = np.asarray(records["done"]) > 0
  minutes = num_envs * num_steps * ctrl_dt / 60.0
  mean = lambda key: float(metrics[key].mean()) if key in metrics else None  # noqa: E731
  if "termination/fall" in metrics:
    falls = metrics["termination/fall"] > 0
  else:
    falls = done & ~(np.asarray(records["truncation"]) > 0)
  nonfinite = ~np.isfinite(reward) | np.asarray(records["action_nonfinite"])
  if "termination/nonfinite" in metrics:
    nonfinite |= metrics["termination/nonfinite"] > 0
  episodes = done.sum() + num_envs - done[-1].sum()
  torque = None
  if "abs_torque" in records:
    alive = ~done
    torque = float((np.asarray(records["abs_torque"]) * alive).sum() / max(alive.sum(), 1))
  mimic = {}
  if "kpi/clip_completed" in metrics:   # motion imitation
    completed = float(metrics["kpi/clip_completed"].sum())
    ended = completed + float(falls.sum())
    mm = lambda key: 1e3 * float(metrics[key].mean())  # noqa: E731
    mimic = {"success_rate": completed / ended if ended > 0 else None,
             "joint_pos_error": mean("kpi/joint_pos_error"),
             "keypoint_error_mm": mm("kpi/keypoint_error"),
             "keypoint_error_local_mm": mm("kpi/keypoint_error_local"),
             "feet_distance_error_mm": mm("kpi/feet_distance_error")}
  return {
      "lin_vel_error": mean("kpi/lin_vel_error" if "kpi/lin_vel_error" in metrics
                            else "kpi/vel_error"),  # PointMass's name of the same error
      "ang_vel_error": mean("kpi/ang_vel_error"),
      "base_speed": mean("kpi/base_speed"),
      "command_speed": mean("kpi/command_speed"),  # the same on both sides: not compared
      **mimic,
      "falls_per_env_minute": float(falls.sum() / minutes),
      "mean_episode_length_s": float(num_envs * num_steps * ctrl_dt / episodes),
      "mean_reward_per_step": float(np.nanmean(reward)) if np.isfinite(reward).any() else None,
      "mean_abs_torque": torque,
      "nonfinite_steps": float(nonfinite.sum()),
  }


def per_clip_kpis(records: dict, clip_names: Sequence[str], ctrl_dt: float
                  ) -> dict[str, dict[str, float | None]]:
  """`compute_kpis` over the steps of each clip (motion imitation), with the seconds
  each clip was played."""
  clips = np.asarray(records["clip"])
  out = {}
  for c, name in enumerate(clip_names):
    steps = clips == c
    if not steps.any():
      out[name] = {"seconds": 0.0}
      continue
    picked = jax.tree.map(lambda x: np.asarray(x)[steps][:, None], records)
    kpis = compute_kpis({k: v for k, v in picked.items() if k != "clip"}, ctrl_dt)
    out[name] = {"seconds": float(steps.sum() * ctrl_dt),
                 **{k: kpis[k] for k in ("success_rate", "keypoint_error_mm",
                                         "keypoint_error_local_mm", "joint_pos_error")}}
  return out


KPI_RECORD_KEYS = ("reward", "done", "truncation", "metrics", "action_nonfinite",
                   "abs_torque")  # the `rollout` records compute_kpis reads


def _finite(x: float | None) -> bool:
  return x is not None and math.isfinite(x)


def paired_standard_errors(records: dict, ref_records: dict,
                           ctrl_dt: float) -> dict[str, float | None]:
  """Jackknife standard error, over envs, of each KPI's difference records - ref_records.
  Env i of one run pairs with env i of the other (same initial state and commands), so
  leaving it out of both keeps the spread the two runs share out of the error. None for
  one env, or for a KPI that is missing or not finite on a side."""
  runs = [{k: r[k] for k in KPI_RECORD_KEYS if k in r} for r in (records, ref_records)]
  num_envs = np.asarray(runs[0]["reward"]).shape[1]
  if num_envs < 2:
    return dict.fromkeys(DEFAULT_TOLERANCES)

  def differences(envs: np.ndarray) -> dict[str, float | None]:
    a, b = (compute_kpis(jax.tree.map(lambda x: np.asarray(x)[:, envs], r), ctrl_dt)
            for r in runs)
    return {k: a[k] - b[k] if _finite(a.get(k)) and _finite(b.get(k)) else None
            for k in DEFAULT_TOLERANCES}
  left_out = [differences(np.delete(np.arange(num_envs), i)) for i in range(num_envs)]
  out = {}
  for key in DEFAULT_TOLERANCES:
    values = [d[key] for d in left_out]
    if any(v is None for v in values):
      out[key] = None
      continue
    values = np.asarray(values)
    out[key] = float(np.sqrt((num_envs - 1) / num_envs
                             * np.sum((values - values.mean()) ** 2)))
  return out


def compare(mjx_kpis: dict, ref_kpis: dict, tolerances: dict[str, tuple[float, float]],
            standard_errors: dict[str, float | None] | None = None
            ) -> dict[str, dict[str, Any]]:
  """Per KPI: both values, mjx - reference, relative difference, tolerance, verdict; with
  `standard_errors` (`paired_standard_errors`) also the difference's standard error and
  whether the tolerance resolves it (tolerance >= 2 standard errors)."""
  out = {}
  for key, (tol_abs, tol_rel) in tolerances.items():
    if key not in mjx_kpis and key not in ref_kpis:
      continue   # a KPI of another task
    a, b = mjx_kpis.get(key), ref_kpis.get(key)
    row = {"mjx": a, "reference": b, "diff": None, "rel_diff": None, "tol_abs": tol_abs,
           "tol_rel": tol_rel, "verdict": "n/a", "diff_se": None, "resolved": None}
    if _finite(a) and _finite(b):
      diff = a - b
      bound = max(tol_abs, tol_rel * abs(b))
      row["diff"] = diff
      row["rel_diff"] = diff / abs(b) if b != 0 else None
      row["verdict"] = "pass" if abs(diff) <= bound + 1e-12 else "fail"
      se = (standard_errors or {}).get(key)
      if se is not None:
        row["diff_se"], row["resolved"] = se, bool(bound + 1e-12 >= 2.0 * se)
    out[key] = row
  return out


# ---------------------------------------------------------------------- evaluate


def evaluate(policy_path: str | os.PathLike, physics: str = "both", num_envs: int = 32,
             seconds: float = 10.0, sets: dict[str, Any] | None = None,
             reference: ReferencePhysics = ReferencePhysics(),
             keep_randomization: bool = False, keep_noise: bool = False, seed: int = 0,
             tolerances: dict[str, tuple[float, float]] | None = None,
             record_trajectories: bool = False, progress: bool = True) -> dict[str, Any]:
  """Runs the policy in the requested physics; returns the JSON-able result (plus
  'trajectories' {physics: {'qpos', 'qvel', 'ctrl', 'done'}} numpy arrays [T, N, ...]
  with `record_trajectories`)."""
  import envs  # noqa: PLC0415
  from pvp_jax.policy import load_policy, read_policy_file, stored_config  # noqa: PLC0415
  from pvp_jax.training import wrap_env  # noqa: PLC0415

  check_run_args(physics, num_envs, seconds)
  sets = dict(sets or {})
  tolerances = {**DEFAULT_TOLERANCES, **(tolerances or {})}
  payload = read_policy_file(policy_path)
  config = stored_config(payload, policy_path)
  env_cfg = eval_env_config(config, sets, keep_randomization, keep_noise)
  env = envs.make(config.env.name, config=env_cfg)
  kinds = ("mjx", "reference") if physics == "both" else (physics,)
  if "reference" in kinds and not isinstance(env, HumanoidEnv):
    raise ConfigError(f"--physics {physics}: the policy's env {config.env.name!r} has no "
                      "MuJoCo physics to replace (needs a humanoid task, envs/humanoid.py); "
                      "allowed for it: --physics mjx")
  sizes = env.observation_size
  if int(np.prod(sizes["state"])) != int(payload["proprio_dim"]) or (
      int(env.action_size) != int(payload["action_dim"])):
    given = " ".join(f"--set {k}={v!r}" for k, v in sets.items()) or "no --set"
    raise ConfigError(f"the evaluation env ({given}) has proprio dim "
                      f"{int(np.prod(sizes['state']))} and {env.action_size} actions; the "
                      f"policy {policy_path} takes {payload['proprio_dim']} and gives "
                      f"{payload['action_dim']}")
  policy = load_policy(policy_path, env=env)
  ctrl_dt = ctrl_dt_of(env)
  num_steps = int(round(seconds / ctrl_dt))
  if num_steps < 1:
    raise ConfigError(f"--seconds got {seconds}; allowed: at least one control step "
                      f"(ctrl_dt={ctrl_dt} s)")
  episode_length = episode_length_of(config, env, sets)
  clip_lengths = getattr(env, "clip_lengths", None)
  if clip_lengths and "env.episode_length" not in sets:
    episode_length = max(episode_length, max(clip_lengths))   # every clip can end
  envs_by_kind = {"mjx": env}
  if "reference" in kinds:
    envs_by_kind["reference"] = reference_env_class(type(env))(
        nominal_physics(env.config, envs.default_config(config.env.name)), reference)

  keys = jax.random.split(jax.random.PRNGKey(seed), num_envs)
  wrapped = {k: wrap_env(e, episode_length, num_envs, seed) for k, e in envs_by_kind.items()}
  # The envs share reset code, config and keys, so their initial states (and every
  # command after them) are identical. Each kind resets with its own model: a structural
  # lever on the MJX side (floor pairs only) gives its mjx.Data other contact shapes.
  initial = {k: jax.jit(w.reset)(keys) for k, w in wrapped.items()}
  if clip_lengths:   # motion imitation: env i plays clip i mod C from its first frame
    assigned = jnp.arange(num_envs, dtype=jnp.int32) % len(clip_lengths)
    for state in initial.values():
      state.info["assigned_clip"] = assigned
  result: dict[str, Any] = {
      "policy": {"path": str(policy_path), "env_name": config.env.name,
                 "algorithm": policy.config.algorithm, "srl_method": policy.config.srl.method,
                 **{k: payload[k] for k in ("pvp_jax_version", "seed", "proprio_dim",
                                            "action_dim")}},
      "num_envs": num_envs, "seconds": num_steps * ctrl_dt, "control_steps": num_steps,
      "seed": seed, "env_overrides": sets, "randomization": bool(keep_randomization),
      "observation_noise": bool(keep_noise), "episode_length": episode_length,
      "physics": {}, "kpis": {}, "timing_s": {}}
  trajectories, records_by_kind = {}, {}
  for kind in kinds:
    if progress:
      print(f"[evaluate] {kind}: compiling and running {num_envs} envs x {num_steps} steps",
            file=sys.stderr, flush=True)
    fn = jax.jit(functools.partial(rollout, wrapped[kind], policy.act, num_steps,
                                   record_trajectories=record_trajectories))
    t0 = time.perf_counter()
    compiled = fn.lower(initial[kind]).compile()
    t1 = time.perf_counter()
    records = jax.device_get(compiled(initial[kind]))
    t2 = time.perf_counter()
    result["physics"][kind] = physics_info(envs_by_kind[kind], kind)
    result["kpis"][kind] = compute_kpis(records, ctrl_dt)
    if clip_lengths:
      result.setdefault("per_clip", {})[kind] = per_clip_kpis(records, env.clip_names, ctrl_dt)
    records_by_kind[kind] = records
    result["timing_s"][kind] = {"compile": t1 - t0, "run": t2 - t1}
    if record_trajectories:
      trajectories[kind] = {k: np.asarray(records[k]) for k in TRAJECTORY_FIELDS + ("done",)}
  if physics == "both":
    standard_errors = paired_standard_errors(records_by_kind["mjx"],
                                             records_by_kind["reference"], ctrl_dt)
    result["comparison"] = compare(result["kpis"]["mjx"], result["kpis"]["reference"],
                                   tolerances, standard_errors)
    verdicts = [r["verdict"] for r in result["comparison"].values()]
    result["verdict"] = "fail" if "fail" in verdicts else "pass"
    result["unresolved"] = [k for k, r in result["comparison"].items()
                            if r["resolved"] is False]
  if record_trajectories:
    result["trajectories"] = trajectories
  return result


def check_run_args(physics: str, num_envs: int, seconds: float) -> None:
  if physics not in PHYSICS:
    raise ConfigError(f"--physics got {physics!r}; allowed: one of {list(PHYSICS)}")
  if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
    raise ConfigError(f"--num-envs got {num_envs!r}; allowed: an integer >= 1")
  if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
    raise ConfigError(f"--seconds got {seconds!r}; allowed: a number > 0")


# -------------------------------------------------------------------------- output


def _fmt(x: float | None, signed: bool = False, percent: bool = False) -> str:
  if x is None:
    return "n/a"
  if percent:
    return f"{100 * x:+.1f}%"
  return f"{x:+.4g}" if signed else f"{x:.4g}"


def format_table(result: dict[str, Any]) -> str:
  """A small text table: the physics of each side, then one row per KPI."""
  lines = [f"policy {result['policy']['path']} ({result['policy']['env_name']}), "
           f"{result['num_envs']} envs x {result['seconds']:g} s "
           f"({result['control_steps']} control steps)"]
  for kind, info in result["physics"].items():
    extra = ", ".join(f"{k} {v}" for k, v in info.items() if k != "engine")
    lines.append(f"  {kind}: {info['engine']}; {extra}")
  kinds = list(result["kpis"])
  header = f"{'KPI':<30}" + "".join(f" {k:>11}" for k in kinds)
  if "comparison" in result:
    header += f" {'diff':>10} {'se':>9} {'rel':>8} {'tolerance':>12}  verdict"
  lines.append(header)
  for key in DEFAULT_TOLERANCES:
    if all(result["kpis"][k].get(key) is None for k in kinds):
      continue   # not a KPI of this task
    name = f"{key} ({KPI_UNITS[key]})" if KPI_UNITS[key] else key
    row = f"{name:<30}" + "".join(f" {_fmt(result['kpis'][k].get(key)):>11}" for k in kinds)
    if "comparison" in result:
      c = result["comparison"][key]
      tol = f"{c['tol_abs']:g} | {100 * c['tol_rel']:g}%"
      row += (f" {_fmt(c['diff'], signed=True):>10} {_fmt(c.get('diff_se')):>9}"
              f" {_fmt(c['rel_diff'], percent=True):>8} {tol:>12}  {c['verdict']}")
    lines.append(row)
  command_speed = next(iter(result["kpis"].values())).get("command_speed")
  if command_speed is not None:
    lines.append(f"command speed, mean |cmd_xy| (the same on each side): {command_speed:.4g} m/s")
  for kind, clips in result.get("per_clip", {}).items():
    lines.append(f"per clip, {kind}: {'clip':<20} {'s':>6} {'success':>8} "
                 f"{'keypoint mm':>12} {'local mm':>9} {'joint rad':>10}")
    for name, row in clips.items():
      lines.append(f"{'':<15}{name:<20} {row['seconds']:>6.1f} "
                   f"{_fmt(row.get('success_rate')):>8} {_fmt(row.get('keypoint_error_mm')):>12} "
                   f"{_fmt(row.get('keypoint_error_local_mm')):>9} "
                   f"{_fmt(row.get('joint_pos_error')):>10}")
  if "verdict" in result:
    lines.append(f"verdict: {result['verdict']}")
  if result.get("unresolved"):
    lines.append(f"not resolved with {result['num_envs']} envs (tolerance under 2 standard "
                 f"errors): {', '.join(result['unresolved'])}; a pass there is weak "
                 "evidence, run more envs (--num-envs)")
  return "\n".join(lines)


def _json_ready(x: Any) -> Any:
  """NaN/inf -> None, numpy scalars -> Python, so the file is strict JSON."""
  if isinstance(x, dict):
    return {str(k): _json_ready(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [_json_ready(v) for v in x]
  if isinstance(x, (np.floating, float)):
    return float(x) if math.isfinite(x) else None
  if isinstance(x, (np.integer,)):
    return int(x)
  if isinstance(x, np.bool_):
    return bool(x)
  return x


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


def build_parser() -> argparse.ArgumentParser:
  p = argparse.ArgumentParser(prog="python -m pvp_jax.evaluate", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--policy", required=True, type=pathlib.Path,
                 help="policy file (a training run writes <workdir>/policy.msgpack)")
  p.add_argument("--physics", default="both", choices=PHYSICS)
  p.add_argument("--num-envs", type=int, default=32)
  p.add_argument("--seconds", type=float, default=10.0, help="simulated time per env")
  p.add_argument("--set", action="append", default=[], metavar="env.overrides.KEY=VALUE",
                 help="task config override for the evaluation, e.g. "
                      "env.overrides.sim_dt=0.005; repeatable. physics.* and sim_dt act on "
                      "the MJX side (the reference runs the nominal physics at its own "
                      "timestep and iterations), other task keys on both; or "
                      "env.episode_length=STEPS (the time-out)")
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
                 help=f"JSON result (default: {DEFAULT_OUT} beside the policy file)")
  p.add_argument("--trajectories", type=pathlib.Path, default=None,
                 help="also write <field>_<physics> arrays [T, N, ...] to this .npz: qpos, "
                      "qvel after each control step, the ctrl held during it, done (an env "
                      "that is done shows its reset state)")
  p.add_argument("--strict", action="store_true", help="exit 1 when a verdict fails")
  return p


def main(argv: Sequence[str] | None = None) -> int:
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
    reference = ReferencePhysics(args.reference_dt, args.reference_iterations,
                                 args.reference_ls_iterations)
    check_run_args(args.physics, args.num_envs, args.seconds)
    if not args.policy.is_file():
      raise ConfigError(f"--policy {args.policy}: no such file (a training run writes "
                        "<workdir>/policy.msgpack)")
    if args.physics != "mjx" and args.keep_randomization:
      raise ConfigError(f"--keep-randomization with --physics {args.physics}: the MuJoCo C "
                        "reference runs the nominal model; allowed with --physics mjx only")
    result = evaluate(args.policy, args.physics, args.num_envs, args.seconds, sets, reference,
                      args.keep_randomization, args.keep_noise, args.seed, tolerances,
                      record_trajectories=args.trajectories is not None)
  except (ConfigError, PolicyError) as e:
    exit_with_usage_error(parser.prog, e)
  trajectories = result.pop("trajectories", None)
  out = args.out or args.policy.parent / DEFAULT_OUT
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(_json_ready(result), indent=2, allow_nan=False) + "\n")
  if trajectories is not None:
    args.trajectories.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.trajectories, **{f"{field}_{kind}": value
                                              for kind, rec in trajectories.items()
                                              for field, value in rec.items()})
  print(format_table(result))
  print(f"[evaluate] wrote {out}")
  if args.strict and result.get("verdict") == "fail":
    return 1
  return 0


if __name__ == "__main__":
  sys.exit(main())
