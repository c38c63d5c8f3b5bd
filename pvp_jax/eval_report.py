"""The evaluator's report: the text table of a result (a side per column, the comparison
after, a table per held command) and its strict-JSON form."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pvp_jax.kpis import DEFAULT_TOLERANCES, KPI_UNITS


def _fmt(x: float | None, signed: bool = False, percent: bool = False) -> str:
  if x is None:
    return "n/a"
  if percent:
    return f"{100 * x:+.1f}%"
  return f"{x:+.4g}" if signed else f"{x:.4g}"


def _kpi_rows(block: dict[str, Any]) -> list[str]:
  """One row per KPI of a `_kpi_block` (a side per column, the comparison after)."""
  kinds = list(block["kpis"])
  comparison = block.get("comparison")
  header = f"{'KPI':<30}" + "".join(f" {k:>11}" for k in kinds)
  if comparison:
    header += f" {'diff':>10} {'se':>9} {'rel':>8} {'tolerance':>12}  verdict"
  lines = [header]
  for key in DEFAULT_TOLERANCES:
    if all(block["kpis"][k].get(key) is None for k in kinds):
      continue   # not a KPI of this task
    name = f"{key} ({KPI_UNITS[key]})" if KPI_UNITS[key] else key
    row = f"{name:<30}" + "".join(f" {_fmt(block['kpis'][k].get(key)):>11}" for k in kinds)
    if comparison:
      c = comparison[key]
      tol = f"{c['tol_abs']:g} | {100 * c['tol_rel']:g}%"
      row += (f" {_fmt(c['diff'], signed=True):>10} {_fmt(c.get('diff_se')):>9}"
              f" {_fmt(c['rel_diff'], percent=True):>8} {tol:>12}  {c['verdict']}")
    lines.append(row)
  return lines


def format_table(result: dict[str, Any]) -> str:
  """A small text table: the physics of each side, then one row per KPI (and a table
  per held command)."""
  lines = [f"policy {result['policy']['path']} ({result['policy']['env_name']}), "
           f"{result['num_envs']} envs x {result['seconds']:g} s "
           f"({result['control_steps']} control steps)"]
  for kind, info in result["physics"].items():
    extra = ", ".join(f"{k} {v}" for k, v in info.items() if k != "engine")
    lines.append(f"  {kind}: {info['engine']}; {extra}")
  if "commands" in result:
    lines.append(f"all {len(result['commands'])} commands pooled:")
  lines += _kpi_rows(result)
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
  for entry in result.get("commands", []):
    vx, vy, wz = entry["command"]
    lines.append("")
    lines.append(f"command vx {vx:+.3g} m/s, vy {vy:+.3g} m/s, wz {wz:+.3g} rad/s"
                 + (f": verdict {entry['verdict']}" if "verdict" in entry else ""))
    lines += _kpi_rows(entry)
    for kind, k in entry["kpis"].items():
      lines.append(f"  achieved, {kind}: vx {_fmt(k.get('forward_vel'))} m/s, vy "
                   f"{_fmt(k.get('lateral_vel'))} m/s, wz {_fmt(k.get('yaw_rate'))} rad/s")
  return "\n".join(lines)


def json_ready(x: Any) -> Any:
  """NaN/inf -> None, numpy scalars -> Python, so the file is strict JSON."""
  if isinstance(x, dict):
    return {str(k): json_ready(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [json_ready(v) for v in x]
  if isinstance(x, (np.floating, float)):
    return float(x) if math.isfinite(x) else None
  if isinstance(x, (np.integer,)):
    return int(x)
  if isinstance(x, np.bool_):
    return bool(x)
  return x
