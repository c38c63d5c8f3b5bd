"""Per-iteration metrics to JSONL, TensorBoard and (optionally) Weights & Biases, plus a
progress bar. The host calls `log` once per iteration with plain floats."""

from __future__ import annotations

import json
import math
import os
import pathlib
import subprocess
import time
from typing import Any, Mapping

import numpy as np

METRICS_FILE = "metrics.jsonl"
# One line per train.run call on the workdir: when it started, its iterations and its
# wall-clock seconds (build, compile, training, checkpoints).
WALL_CLOCK_FILE = "wall_clock.jsonl"


def to_scalars(metrics: Mapping[str, Any]) -> dict[str, float]:
  """Flattens a metrics dict of 0-d arrays to floats (non-finite values kept as NaN so
  a broken run is visible, never hidden)."""
  out = {}
  for key, value in metrics.items():
    arr = np.asarray(value)
    if arr.size != 1:
      raise ValueError(f"metric {key!r} has shape {arr.shape}; the logger takes scalars")
    out[key] = float(arr.reshape(()))
  return out


class RunLogger:
  """Writes one JSON line per iteration and seed to `workdir/metrics.jsonl` (long format:
  `iteration`, `seed`, then the metrics) and the same scalars to TensorBoard event files
  (one run per seed); W&B when enabled (offline mode works with no network)."""

  def __init__(self, workdir: str | os.PathLike, *, tensorboard: bool = True,
               wandb: bool = False, wandb_project: str = "pvp_jax",
               wandb_mode: str = "offline", run_name: str | None = None,
               config: Mapping[str, Any] | None = None,
               resume_iteration: int | None = None):
    """`resume_iteration`: continue a run restored at that iteration; records logged at or
    after it by the interrupted run are dropped so that no iteration appears twice."""
    self.workdir = pathlib.Path(workdir)
    self.workdir.mkdir(parents=True, exist_ok=True)
    resume = resume_iteration is not None
    if resume and (self.workdir / METRICS_FILE).exists():
      kept = [r for r in read_metrics(self.workdir) if r["iteration"] < resume_iteration]
      with open(self.workdir / METRICS_FILE, "w") as f:
        f.writelines(json.dumps(r, allow_nan=True) + "\n" for r in kept)
    self._jsonl = open(self.workdir / METRICS_FILE, "a" if resume else "w")
    self._tensorboard = tensorboard
    self._tb_writers = {}
    self._wandb = None
    if wandb:
      try:
        import wandb as wandb_lib
      except ImportError as e:
        raise ImportError("log.wandb=True needs the wandb package: "
                          "pip install -e '.[wandb]'") from e
      self._wandb = wandb_lib.init(project=wandb_project, name=run_name, mode=wandb_mode,
                                   dir=str(self.workdir), config=dict(config or {}),
                                   resume="allow" if resume else None)

  def _tb_writer(self, seed: int):
    if seed not in self._tb_writers:
      from tensorboardX import SummaryWriter
      self._tb_writers[seed] = SummaryWriter(str(self.workdir / "tensorboard" / f"seed_{seed}"))
    return self._tb_writers[seed]

  def log(self, step: int, scalars: Mapping[str, float], seed: int = 0) -> None:
    record = {"iteration": int(step), "seed": int(seed),
              **{k: float(v) for k, v in scalars.items()}}
    self._jsonl.write(json.dumps(record, allow_nan=True) + "\n")
    self._jsonl.flush()
    if self._tensorboard:
      writer = self._tb_writer(seed)
      for key, value in scalars.items():
        if math.isfinite(value):
          writer.add_scalar(key, value, global_step=int(step))
    if self._wandb is not None:
      self._wandb.log({f"seed_{seed}/{k}": v for k, v in scalars.items()}, step=int(step))

  def close(self) -> None:
    self._jsonl.close()
    for writer in self._tb_writers.values():
      writer.close()
    if self._wandb is not None:
      self._wandb.finish()


class DiscardLogger:
  """RunLogger's stand-in on the processes other than process 0 of a multi-process run:
  process 0 logs the metrics, which every process holds."""

  def log(self, step: int, scalars: Mapping[str, float], seed: int = 0) -> None:
    del step, scalars, seed

  def close(self) -> None:
    pass


def read_metrics(workdir: str | os.PathLike) -> list[dict[str, float]]:
  path = pathlib.Path(workdir) / METRICS_FILE
  if not path.exists():
    raise FileNotFoundError(f"no {METRICS_FILE} in {workdir}")
  lines = [line for line in path.read_text().splitlines() if line.strip()]
  records = []
  for number, line in enumerate(lines, 1):
    try:
      records.append(json.loads(line))
    except json.JSONDecodeError as e:
      if number == len(lines):   # the last line of a run still writing it, or killed
        break
      raise ValueError(f"{path}: line {number} is not JSON ({e})") from e
  return records


def append_wall_clock(workdir: str | os.PathLike, started: str, seconds: float,
                      from_iteration: int, to_iteration: int) -> None:
  with open(pathlib.Path(workdir) / WALL_CLOCK_FILE, "a") as f:
    f.write(json.dumps({"started": started, "seconds": round(seconds, 3),
                        "from_iteration": from_iteration, "to_iteration": to_iteration}) + "\n")


def wall_clock_seconds(workdir: str | os.PathLike) -> float | None:
  """The wall-clock seconds of every train.run call on `workdir` (a run stopped and
  resumed counts each part); None for a workdir without the file."""
  path = pathlib.Path(workdir) / WALL_CLOCK_FILE
  if not path.exists():
    return None
  return float(sum(json.loads(line)["seconds"] for line in path.read_text().splitlines()
                   if line.strip()))


class Progress:
  """tqdm bar: iteration, env steps, steps/s, ETA and the latest mean return."""

  def __init__(self, total_iterations: int, start_iteration: int, steps_per_iteration: int,
               disable: bool = False):
    from tqdm.auto import tqdm
    self._steps_per_iteration = steps_per_iteration
    self._bar = tqdm(total=total_iterations, initial=start_iteration, unit="it",
                     dynamic_ncols=True, disable=disable)
    self._last_time = time.perf_counter()

  def update(self, iterations_done: int, iteration: int, mean_return: float | None) -> float:
    """Advances the bar; returns the env steps/s of the chunk just done."""
    now = time.perf_counter()
    steps_per_second = iterations_done * self._steps_per_iteration / max(now - self._last_time,
                                                                         1e-9)
    self._last_time = now
    postfix = {"env_steps": f"{(iteration + 1) * self._steps_per_iteration:.3g}",
               "steps/s": f"{steps_per_second:.3g}"}
    if mean_return is not None and math.isfinite(mean_return):
      postfix["return"] = f"{mean_return:.3f}"
    self._bar.set_postfix(postfix, refresh=False)
    self._bar.update(iterations_done)
    return steps_per_second

  def close(self) -> None:
    self._bar.close()


def git_commit(path: str | os.PathLike) -> str | None:
  """The commit of the checkout holding `path`, or None outside a git checkout."""
  try:
    out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=path, capture_output=True,
                         text=True, timeout=5, check=True)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                           cwd=path, capture_output=True, text=True, timeout=5).stdout
    return out.stdout.strip() + ("-dirty" if dirty.strip() else "")
  except (OSError, subprocess.SubprocessError):
    return None
