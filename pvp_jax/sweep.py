"""Sweep launcher: a grid of config overrides, every point training its seeds vmapped in
one program.

    python -m pvp_jax.sweep --config experiments/mimic.py --workdir runs/sweep \\
        --grid srl.coef=0.1,0.5,1.0 --grid srl.interval=1,50,100 --seeds 3 \\
        [--set srl.method=pvp] [--jobs 2]

Each point gets its own workdir named after its values; a point whose run finished is
skipped, an interrupted one (or one given more iterations or `--env-steps` than it ran)
continues from its last checkpoint. With `--jobs N` points run
N at a time in subprocesses, each on its own GPU (CUDA_VISIBLE_DEVICES). SIGTERM stops
the running points after their current block with a checkpoint and starts no new one;
the sweep exits 143, and the same command continues it.
"""

from __future__ import annotations

import argparse
import ast
import itertools
import math
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Sequence

import ml_collections

from pvp_jax import config as config_lib
from pvp_jax import logger, train
from pvp_jax.config import ConfigError, overrides_name

PROG = "python -m pvp_jax.sweep"
# A compile ahead still running after this long is stuck: the point compiles itself.
COMPILE_AHEAD_TIMEOUT_S = 1800
COMPILE_AHEAD_MODES = ("auto", "on", "off")  # --compile-ahead, the sweep's and the study's


def parse_value(text: str) -> Any:
  """'0.5' -> 0.5, '3' -> 3, 'True' -> True, 'pvp' -> 'pvp'."""
  try:
    return ast.literal_eval(text)
  except (ValueError, SyntaxError):
    return text


def parse_assignment(text: str, flag: str) -> tuple[str, str]:
  key, sep, values = text.partition("=")
  if not sep or not key or not values:
    raise ConfigError(f"{flag} {text!r}: expected KEY=VALUE[,VALUE...], e.g. srl.coef=0.1,0.5")
  return key.strip(), values


def grid_points(grid: Sequence[str]) -> list[dict[str, Any]]:
  """Cartesian product of `KEY=V1,V2,...` entries, in the order given."""
  axes = []
  for entry in grid:
    key, values = parse_assignment(entry, "--grid")
    if any(key == k for k, _ in axes):
      raise ConfigError(f"--grid key {key!r} given twice")
    axes.append((key, [parse_value(v) for v in values.split(",")]))
  return [dict(zip([k for k, _ in axes], combo))
          for combo in itertools.product(*[v for _, v in axes])]


def _config_flags(config_path: str, overrides: dict[str, Any]) -> list[str]:
  return [f"--config={config_path}"] + [f"--config.{k}={v}" for k, v in overrides.items()]


def checked_points(args: argparse.Namespace, backend: str | None = None):
  """(points, their resolved configs, each point's overrides, the points dropped as the
  same run as an earlier one); every point's config is loaded before anything runs, so a
  typo fails in seconds. A point keeps only the grid keys that change its run
  (`config.is_inert`): PPO in a grid over srl.interval is one point, `srl.method=none`.
  Configs resolve for `backend` (default this machine's: a CPU shrinks them)."""
  if args.seeds < 1:
    raise ConfigError(f"--seeds got {args.seeds}; allowed: an integer >= 1")
  if args.jobs < 1:
    raise ConfigError(f"--jobs got {args.jobs}; allowed: an integer >= 1")
  if args.env_steps is not None and args.env_steps <= 0:
    raise ConfigError(f"--env-steps got {args.env_steps:g}; allowed: a number > 0")
  points = grid_points(args.grid)
  common = {k: parse_value(v) for k, v in (parse_assignment(s, "--set") for s in args.set)}
  common["num_seeds"] = args.seeds
  kept, configs, overrides, same_runs = [], [], [], []
  for point in points:
    try:
      point_overrides = {**common, **point}
      config = train.load_config(args.config, point_overrides, backend)
      if args.env_steps is not None:  # the same budget for every point, whatever its batch
        # in whole log.every blocks: a shorter last block would compile a program of its own
        block = config.num_envs * config.num_steps * config.log.every
        point_overrides["num_iterations"] = (math.ceil(args.env_steps / block)
                                             * config.log.every)
        config = train.load_config(args.config, point_overrides, backend)
    except ConfigError as e:
      if not point:
        raise
      raise ConfigError(f"point {overrides_name(point)}: {e}") from e
    effective = {k: v for k, v in point.items() if not config_lib.is_inert(config, k)}
    if effective in kept:
      same_runs.append(f"{overrides_name(point)}: the same run as {overrides_name(effective)}")
      continue
    kept.append(effective)
    configs.append(config)
    overrides.append(point_overrides)
  return kept, configs, overrides, same_runs


def as_saved(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
  """`config` as a run of it on this machine saves it in config.json: physics.impl
  'auto' resolved."""
  from pvp_jax.training.factory import resolved_physics_impl  # noqa: PLC0415 (jax)

  return config_lib.with_physics_impl(config, resolved_physics_impl(config))


def check_continues(workdir: pathlib.Path, config: ml_collections.ConfigDict) -> None:
  """A point's folder that holds a run (finished or stopped) continues only that run: a
  point whose config now trains otherwise (another --set, more or other seeds) fails,
  naming the key, instead of being skipped as finished or resumed from a checkpoint of
  another run."""
  differences = config_lib.run_differences(train.saved_config(workdir), as_saved(config))
  if not differences:
    return
  key, (saved, new) = next(iter(differences.items()))
  seeds = (" (more seeds of a point: the same command with --seeds N --set seed_offset=K "
           "and another --workdir)" if key in config_lib.SEED_KEYS else "")
  raise ConfigError(f"point {workdir.name}: {workdir} holds a run with config key {key!r} = "
                    f"{saved!r}, this sweep gives {new!r}; allowed: the same run (only its "
                    f"iterations may grow), or another --workdir{seeds}")


def _compiles_ahead(args: argparse.Namespace) -> bool:
  """Whether the next point compiles while one trains (from the end of the point's own
  compile, so the two never compile, or build Warp's kernels, at once): with --jobs 1 and
  the cache on, on a GPU for --compile-ahead auto (there the GPU idles while a point
  compiles; on a CPU the compile would take the cores the training uses)."""
  if args.compile_ahead == "off" or train.compilation_cache_folder(args.compilation_cache) is None:
    return False
  if args.compile_ahead == "on":
    return True
  import jax  # noqa: PLC0415
  return jax.default_backend() == "gpu"


def _start_compile(args: argparse.Namespace, point_overrides: dict[str, Any],
                   name: str) -> tuple[subprocess.Popen, str, Any]:
  """`pvp_jax.train --compile_only` of a point in a subprocess that takes no GPU memory
  up front; (process, point name, its output file)."""
  output = tempfile.TemporaryFile(mode="w+")
  cache = train.compilation_cache_folder(args.compilation_cache)
  cmd = [sys.executable, "-m", "pvp_jax.train", "--compile_only",
         f"--compilation_cache={cache}", *_config_flags(args.config, point_overrides)]
  env = {**os.environ, "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
  proc = subprocess.Popen(cmd, env=env, stdout=output, stderr=subprocess.STDOUT)
  print(f"[sweep] {name}: compiling ahead, in the background", flush=True)
  return proc, name, output


def _wait_for_compile(proc: subprocess.Popen, name: str, output) -> None:
  """Waits for a point's compile (COMPILE_AHEAD_TIMEOUT_S at most); a failed one only
  costs the point its own compile."""
  try:
    proc.wait(timeout=COMPILE_AHEAD_TIMEOUT_S)
  except subprocess.TimeoutExpired:
    proc.kill()
    proc.wait()
  if proc.returncode != 0:
    output.seek(0)
    tail = output.read()[-2000:]
    print(f"[sweep] {name}: compiling ahead failed (exit {proc.returncode}); the point "
          f"compiles itself. Its output ended:\n{tail}", flush=True)
  output.close()


def _report_done(workdir: pathlib.Path) -> None:
  """A finished point's wall clock: build, compile and training of every start of it."""
  seconds = logger.wall_clock_seconds(workdir) or 0.0
  print(f"[sweep] {workdir.name}: done, {seconds / 60:.1f} min of wall clock over its "
        "starts", flush=True)


def build_parser() -> argparse.ArgumentParser:
  parser = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--config", required=True, help="experiment config file")
  parser.add_argument("--workdir", required=True, type=pathlib.Path)
  parser.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="override applied to every point")
  parser.add_argument("--seeds", type=int, default=1, help="seeds per point (vmapped)")
  parser.add_argument("--env-steps", type=float, default=None, metavar="N",
                      help="env steps per seed for every point (sets num_iterations from "
                      "the point's num_envs x num_steps, rounded up to whole log.every "
                      "blocks)")
  parser.add_argument("--jobs", type=int, default=1,
                      help="points run at once, one per GPU (subprocesses)")
  parser.add_argument("--compilation_cache", default=None, metavar="DIR",
                      help="JAX's persistent compilation cache, shared by the points; empty "
                      "turns it off (default: $JAX_COMPILATION_CACHE_DIR, else "
                      f"{train.DEFAULT_COMPILATION_CACHE})")
  parser.add_argument("--compile-ahead", choices=COMPILE_AHEAD_MODES, default="auto",
                      help="with --jobs 1, compile the next point into the compilation "
                      "cache in a subprocess while a point trains (auto: on a GPU)")
  return parser


def main(argv: Sequence[str] | None = None) -> int:
  args = build_parser().parse_args(argv)
  try:
    points, configs, overrides, same_runs = checked_points(args)
  except ConfigError as e:
    train.exit_with_usage_error(PROG, e)
  for line in same_runs:
    print(f"[sweep] {line}, skipped")

  args.workdir.mkdir(parents=True, exist_ok=True)
  todo = []
  for point, config, point_overrides in zip(points, configs, overrides):
    workdir = args.workdir / overrides_name(point)
    if (workdir / train.CONFIG_FILE).exists():
      try:
        check_continues(workdir, config)
      except ConfigError as e:
        train.exit_with_usage_error(PROG, e)
    if (train.is_finished(workdir)
        and train.saved_config(workdir).num_iterations >= config.num_iterations):
      print(f"[sweep] {workdir.name}: finished, skipped")
      continue
    todo.append((point_overrides, config, workdir))
  print(f"[sweep] {len(points)} points x {args.seeds} seeds; {len(todo)} to run")

  if args.jobs == 1:
    train.use_compilation_cache(args.compilation_cache)
    ahead = _compiles_ahead(args)
    compiling = []  # the next point's compile, started once this point has compiled
    for i, (_, config, workdir) in enumerate(todo):
      if compiling:
        _wait_for_compile(*compiling.pop())
      following = todo[i + 1] if ahead and i + 1 < len(todo) else None
      start_next = None
      if following is not None and not train.has_checkpoint(following[2]):
        def start_next(following=following):
          compiling.append(_start_compile(args, following[0], following[2].name))
      print(f"[sweep] {workdir.name}")
      try:
        train.run(config, workdir, resume=train.has_checkpoint(workdir),
                  after_first_block=start_next)
      finally:
        if compiling and not train.is_finished(workdir):
          compiling[0][0].kill()  # the sweep stops here: its next point will not start
          compiling[0][0].wait()
      if not train.is_finished(workdir):  # SIGTERM stopped the point: the sweep stops too
        print("[sweep] stopped by SIGTERM; the same command continues the sweep", flush=True)
        return train.STOPPED_EXIT_CODE
      _report_done(workdir)
    return 0

  cache = train.compilation_cache_folder(args.compilation_cache) or ""
  running: list[tuple[subprocess.Popen, int, str]] = []
  failed = []
  queue = list(todo)
  free_gpus = list(range(args.jobs))
  with train.stop_on_sigterm() as sigterm:
    forwarded = False
    while queue or running:
      if sigterm.is_set() and not forwarded:  # the launcher's SIGTERM stops its points too
        forwarded = True
        queue.clear()
        for proc, _, _ in running:
          proc.send_signal(signal.SIGTERM)
      while queue and free_gpus:
        point_overrides, _, workdir = queue.pop(0)
        gpu = free_gpus.pop(0)
        cmd = [sys.executable, "-m", "pvp_jax.train", "--no_progress",
               f"--compilation_cache={cache}"]
        # an interrupted point (or one given more env steps) continues from its checkpoint
        cmd.append(f"--resume={workdir}" if train.has_checkpoint(workdir)
                   else f"--workdir={workdir}")
        cmd += _config_flags(args.config, point_overrides)
        env = {**os.environ, "CUDA_VISIBLE_DEVICES": str(gpu)}
        print(f"[sweep] {workdir.name} on GPU {gpu}", flush=True)
        running.append((subprocess.Popen(cmd, env=env), gpu, workdir.name))
      ended = [entry for entry in running if entry[0].poll() is not None]
      if not ended:  # a point's GPU goes to the next point as soon as that point ends
        time.sleep(0.2)
      for entry in ended:
        running.remove(entry)
        proc, gpu, name = entry
        if proc.returncode in (train.STOPPED_EXIT_CODE, -signal.SIGTERM):
          queue.clear()  # SIGTERM (before its loop, without a checkpoint): no new points
        elif proc.returncode != 0:
          failed.append(name)
        else:
          _report_done(args.workdir / name)
        free_gpus.append(gpu)
  if failed:
    print(f"[sweep] failed points: {failed}", file=sys.stderr)
    return 1
  unfinished = [workdir.name for _, _, workdir in todo if not train.is_finished(workdir)]
  if unfinished:
    print(f"[sweep] stopped by SIGTERM, unfinished: {unfinished}; the same command "
          "continues the sweep", flush=True)
    return train.STOPPED_EXIT_CODE
  return 0


if __name__ == "__main__":
  sys.exit(main())
