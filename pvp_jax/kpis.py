"""KPIs of an evaluation run, their comparison across physics and its statistics.

KPIs, per physics (means over all envs and control steps unless said otherwise):
  lin_vel_error          m/s    |v_xy - cmd_xy| of the base, body frame (env metric
                                kpi/lin_vel_error)
  ang_vel_error          rad/s  |yaw rate - cmd| (kpi/ang_vel_error)
  base_speed             m/s    |v_xy| of the base, body frame (kpi/base_speed): near 0
                                for a policy that stands; next to command_speed (the
                                mean |cmd_xy|, the same on both sides, reported only)
                                for one that follows its commands
  (held commands only, --command)
  forward_vel_error      m/s    |v_x - cmd_x| of the base, body frame, over the steps
                                that did not end an episode
  lateral_vel_error      m/s    |v_y - cmd_y|, the same steps; next to forward_vel,
                                lateral_vel and yaw_rate (the achieved means, reported
                                only)
  (motion imitation only)
  success_rate           -      mimic: envs whose first episode reaches its clip's end /
                                envs whose first episode ended in the window (each env
                                counts once, so a clip that fails early and restarts
                                many times weighs no more than one tracked to its end;
                                the evaluator starts every episode at its clip's first
                                frame)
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

import math
from typing import Any, Sequence

import jax
import numpy as np

# (absolute, relative) tolerance of each KPI: pass if |mjx - ref| <= max(abs, rel*|ref|).
DEFAULT_TOLERANCES = {
    "lin_vel_error": (0.05, 0.15),
    "ang_vel_error": (0.05, 0.15),
    "base_speed": (0.05, 0.15),
    "forward_vel_error": (0.05, 0.15),
    "lateral_vel_error": (0.05, 0.15),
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
COMMAND_KPIS = ("forward_vel_error", "lateral_vel_error")   # held commands only
ACHIEVED = ("forward_vel", "lateral_vel", "yaw_rate")        # held commands, reported only
KPI_UNITS = {"lin_vel_error": "m/s", "ang_vel_error": "rad/s", "base_speed": "m/s",
             "forward_vel_error": "m/s", "lateral_vel_error": "m/s",
             "success_rate": "", "joint_pos_error": "rad", "keypoint_error_mm": "mm",
             "keypoint_error_local_mm": "mm", "feet_distance_error_mm": "mm",
             "falls_per_env_minute": "1/min",
             "mean_episode_length_s": "s", "mean_reward_per_step": "", "mean_abs_torque": "N m",
             "nonfinite_steps": "count"}
# The rollout records compute_kpis reads: 'base_vel' [T, N, 3] is (v_x, v_y, yaw rate) of
# the base in its frame and 'command' [T, N, 3] the held command, both with --command only.
KPI_RECORD_KEYS = ("reward", "done", "truncation", "metrics", "action_nonfinite",
                   "abs_torque", "base_vel", "command")


def compute_kpis(records: dict, ctrl_dt: float, settle_steps: int = 0
                 ) -> dict[str, float | None]:
  """The KPIs of the module docstring from rollout records (numpy, leaves [T, N, ...]).
  The velocity tracking errors and speeds leave out the first `settle_steps` steps (a
  policy starting from rest needs a moment to reach a held command); the other KPIs
  cover every step."""
  reward = np.asarray(records["reward"], np.float64)
  num_steps, num_envs = reward.shape
  metrics = {k: np.asarray(v, np.float64) for k, v in records["metrics"].items()}
  done = np.asarray(records["done"]) > 0
  alive = ~done   # at a done step the state shown is the reset one
  minutes = num_envs * num_steps * ctrl_dt / 60.0
  mean = lambda key: float(metrics[key].mean()) if key in metrics else None  # noqa: E731
  settled = lambda key: (float(metrics[key][settle_steps:].mean())  # noqa: E731
                         if key in metrics else None)
  if "termination/fall" in metrics:
    falls = metrics["termination/fall"] > 0
  else:
    falls = done & ~(np.asarray(records["truncation"]) > 0)
  nonfinite = ~np.isfinite(reward) | np.asarray(records["action_nonfinite"])
  if "termination/nonfinite" in metrics:
    nonfinite |= metrics["termination/nonfinite"] > 0
  episodes = done.sum() + num_envs - done[-1].sum()
  # over the steps that did not end an episode, from step `start` on
  alive_mean = lambda x, start=0: float(  # noqa: E731
      (x[start:] * alive[start:]).sum() / max(alive[start:].sum(), 1))
  torque = alive_mean(np.asarray(records["abs_torque"])) if "abs_torque" in records else None
  held = {}
  if "base_vel" in records and "command" in records:
    vel, cmd = (np.asarray(records[k], np.float64) for k in ("base_vel", "command"))
    held = {"forward_vel_error": alive_mean(np.abs(vel[..., 0] - cmd[..., 0]), settle_steps),
            "lateral_vel_error": alive_mean(np.abs(vel[..., 1] - cmd[..., 1]), settle_steps),
            **{name: alive_mean(vel[..., i], settle_steps) for i, name in enumerate(ACHIEVED)}}
  mimic = {}
  if "kpi/clip_completed" in metrics:   # motion imitation
    first_end = done.argmax(axis=0)   # each env's first episode end (0 if none)
    ended = done.any(axis=0)
    completed = metrics["kpi/clip_completed"][first_end, np.arange(num_envs)] > 0
    mm = lambda key: 1e3 * float(metrics[key].mean())  # noqa: E731
    mimic = {"success_rate": float(completed[ended].mean()) if ended.any() else None,
             "joint_pos_error": mean("kpi/joint_pos_error"),
             "keypoint_error_mm": mm("kpi/keypoint_error"),
             "keypoint_error_local_mm": mm("kpi/keypoint_error_local"),
             "feet_distance_error_mm": mm("kpi/feet_distance_error")}
  return {
      "lin_vel_error": settled("kpi/lin_vel_error" if "kpi/lin_vel_error" in metrics
                               else "kpi/vel_error"),  # PointMass's name of the same error
      "ang_vel_error": settled("kpi/ang_vel_error"),
      "base_speed": settled("kpi/base_speed"),
      "command_speed": settled("kpi/command_speed"),  # the same on both sides: not compared
      **held,
      **mimic,
      "falls_per_env_minute": float(falls.sum() / minutes),
      "mean_episode_length_s": float(num_envs * num_steps * ctrl_dt / episodes),
      "mean_reward_per_step": float(np.nanmean(reward)) if np.isfinite(reward).any() else None,
      "mean_abs_torque": torque,
      "nonfinite_steps": float(nonfinite.sum()),
  }


def per_clip_kpis(records: dict, clip_names: Sequence[str], ctrl_dt: float
                  ) -> dict[str, dict[str, float | None]]:
  """`compute_kpis` over the envs that play each clip (motion imitation; the evaluator
  gives every env one clip for the whole run), with the seconds each clip was played."""
  clips = np.asarray(records["clip"])
  if (clips != clips[:1]).any():
    raise ValueError("per_clip_kpis: an env changed clips during the run; the evaluator "
                     "assigns each env one clip")
  out = {}
  for c, name in enumerate(clip_names):
    envs = clips[0] == c
    if not envs.any():
      out[name] = {"seconds": 0.0}
      continue
    picked = jax.tree.map(lambda x: np.asarray(x)[:, envs], records)
    kpis = compute_kpis({k: v for k, v in picked.items() if k != "clip"}, ctrl_dt)
    out[name] = {"seconds": float(clips[:, envs].size * ctrl_dt),
                 **{k: kpis[k] for k in ("success_rate", "keypoint_error_mm",
                                         "keypoint_error_local_mm", "joint_pos_error")}}
  return out


def _finite(x: float | None) -> bool:
  return x is not None and math.isfinite(x)


def paired_standard_errors(records: dict, ref_records: dict, ctrl_dt: float,
                           settle_steps: int = 0) -> dict[str, float | None]:
  """Jackknife standard error, over envs, of each KPI's difference records - ref_records.
  Env i of one run pairs with env i of the other (same initial state and commands), so
  leaving it out of both keeps the spread the two runs share out of the error. None for
  one env, or for a KPI that is missing or not finite on a side."""
  runs = [{k: r[k] for k in KPI_RECORD_KEYS if k in r} for r in (records, ref_records)]
  num_envs = np.asarray(runs[0]["reward"]).shape[1]
  if num_envs < 2:
    return dict.fromkeys(DEFAULT_TOLERANCES)

  def differences(envs: np.ndarray) -> dict[str, float | None]:
    a, b = (compute_kpis(jax.tree.map(lambda x: np.asarray(x)[:, envs], r), ctrl_dt,
                         settle_steps)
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


def verdict(comparison: dict[str, dict[str, Any]]) -> tuple[str, list[str]]:
  """('pass' | 'fail', the KPIs not resolved) of a `compare` result."""
  verdicts = [r["verdict"] for r in comparison.values()]
  return ("fail" if "fail" in verdicts else "pass",
          [k for k, r in comparison.items() if r["resolved"] is False])
