"""Training command line.

    python -m pvp_jax.train --config experiments/velocity.py --workdir runs/vel \\
        [--config.srl.method=pvp] [--config.num_seeds=3] [--config.smoke=True]
    python -m pvp_jax.train --resume runs/vel       # continue a stopped or killed run
    python -m pvp_jax.train --resume runs/vel --config.num_iterations=60000  # or longer
    python -m pvp_jax.train ... --config.distributed.coordinator=HOST:PORT \\
        --config.distributed.num_processes=N --config.distributed.process_id=I
                                                    # one of N processes (docs/distributed.md)

The host only logs and checkpoints: every `log.every` iterations run in one jitted call.
The workdir receives `config.json` (the resolved config; physics.impl 'auto' as the
backend it chose), `run_info.json` (package version, git commit, devices),
`metrics.jsonl`, TensorBoard events, `checkpoints/` and `policy.msgpack`: the
deterministic policy of seed 0 (actor + normaliser + config, a few MB at most;
`pvp_jax.policy.load_policy`, `python -m pvp_jax.evaluate`), rewritten with every
checkpoint and at the end. In a run of several processes (pvp_jax.distributed) process 0
writes these files, and every process writes its shards of the checkpoints.
"""

from __future__ import annotations

import contextlib
import copy
import importlib.util
import json
import pathlib
import signal
import sys
import threading
import time
from typing import Any, Callable, NoReturn, Sequence

import jax
import ml_collections
import numpy as np

import pvp_jax
from pvp_jax import config as config_lib
from pvp_jax import distributed
from pvp_jax.checkpoint import Checkpointer, CheckpointError
from pvp_jax.logger import (DiscardLogger, Progress, RunLogger, append_wall_clock, git_commit,
                            to_scalars)
from pvp_jax.policy import policy_file, save_policy

CONFIG_FILE = "config.json"
# JAX's persistent compilation cache: a rerun, resume or sweep point with the same
# shapes loads its compiled training step from disk instead of compiling it again.
DEFAULT_COMPILATION_CACHE = "~/.cache/pvp_jax/jax"
RUN_INFO_FILE = "run_info.json"
DONE_FILE = "DONE"
STOPPED_EXIT_CODE = 128 + signal.SIGTERM  # the CLI's status when SIGTERM stopped a run
USAGE_ERROR_EXIT_CODE = 2  # a CLI's status on a user input error, as argparse's
PEER_FAILURE_EXIT_CODE = 3  # another process of a multi-process run stopped
PROG = "python -m pvp_jax.train"


def exit_with_usage_error(prog: str, error: BaseException | str) -> NoReturn:
  """Ends a CLI on a user input error: its message as one line on stderr, status
  USAGE_ERROR_EXIT_CODE. The message names the key or file, the value and what is
  allowed, which a traceback would bury; other exceptions are bugs and keep theirs."""
  line = " ".join(part.strip() for part in str(error).splitlines() if part.strip())
  print(f"{prog}: error: {line}", file=sys.stderr, flush=True)
  sys.exit(USAGE_ERROR_EXIT_CODE)


def load_config_file(path: str | pathlib.Path) -> ml_collections.ConfigDict:
  """`get_config()` of an experiment file (the same files config_flags reads)."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise config_lib.ConfigError(f"config file {path} does not exist")
  spec = importlib.util.spec_from_file_location(f"pvp_experiment_{path.stem}", path)
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  if not hasattr(module, "get_config"):
    raise config_lib.ConfigError(f"config file {path} defines no get_config()")
  return module.get_config()


def _parent_and_leaf(config: ml_collections.ConfigDict,
                     key: str) -> tuple[ml_collections.ConfigDict, str]:
  """The ConfigDict holding dotted `key`, and its last part; an unknown key fails with
  the keys allowed where it stops."""
  node = config
  parts = key.split(".")
  for i, part in enumerate(parts[:-1]):
    if part not in node or not isinstance(node[part], ml_collections.ConfigDict):
      raise config_lib.ConfigError(
          f"unknown config key {'.'.join(parts[:i + 1])!r} (in {key!r}); "
          f"allowed here: {sorted(node.keys())}")
    node = node[part]
  leaf = parts[-1]
  if leaf not in node:
    raise config_lib.ConfigError(f"unknown config key {key!r}; allowed here: "
                                 f"{sorted(node.keys())}")
  return node, leaf


def set_dotted(config: ml_collections.ConfigDict, key: str, value: Any) -> None:
  """config['a.b.c'] = value with the same unknown-key and type checks as the CLI."""
  node, leaf = _parent_and_leaf(config, key)
  if isinstance(node.get(leaf), tuple) and isinstance(value, list):
    value = tuple(value)
  try:
    node[leaf] = value
  except TypeError as e:
    raise config_lib.ConfigError(f"config key {key!r} got {value!r}: {e}") from e


def load_config(path: str | pathlib.Path, overrides: dict[str, Any] | None = None,
                backend: str | None = None) -> ml_collections.ConfigDict:
  """Experiment file + dotted overrides, resolved (for `backend`, default this
  machine's) and validated."""
  config = load_config_file(path)
  for key, value in (overrides or {}).items():
    set_dotted(config, key, value)
  return config_lib.resolve(config, backend)


def has_checkpoint(workdir: str | pathlib.Path) -> bool:
  directory = pathlib.Path(workdir) / "checkpoints"
  return directory.is_dir() and any(p.name.isdigit() for p in directory.iterdir())


def is_finished(workdir: str | pathlib.Path) -> bool:
  return (pathlib.Path(workdir) / DONE_FILE).exists()


def saved_config(workdir: str | pathlib.Path) -> ml_collections.ConfigDict:
  path = pathlib.Path(workdir) / CONFIG_FILE
  if not path.exists():
    raise config_lib.ConfigError(f"--resume {workdir}: no {CONFIG_FILE} there; is it a run "
                                 "folder?")
  return config_lib.from_json(path.read_text())


def without_idle_srl(scalars: dict[str, float]) -> dict[str, float]:
  """Leaves out the SRL term's metrics of an iteration that did not apply it (srl.interval
  > 1), which the jitted update reports as 0: logged, they would read as a loss of 0
  between the SRL iterations. `srl/active` stays, saying which iterations had the term."""
  if scalars.get("srl/active", 1.0) != 0.0:
    return scalars
  return {k: v for k, v in scalars.items() if not k.startswith("srl/") or k == "srl/active"}


def _seed_scalars(metrics: dict[str, np.ndarray], seed: int, index: int) -> dict[str, float]:
  return without_idle_srl(to_scalars({k: v[seed, index] for k, v in metrics.items()}))


@contextlib.contextmanager
def stop_on_sigterm():
  """A threading.Event that SIGTERM (a scheduler's preemption, `timeout`) sets, so that
  the loop stops after its current block with a checkpoint instead of dying mid-write.
  Repeated SIGTERMs stop it once (a scheduler may signal every process of a job, and a
  sweep launcher forwards its own); SIGKILL ends it at once. Off the main thread it is
  never set."""
  stop = threading.Event()
  if threading.current_thread() is not threading.main_thread():
    yield stop
    return
  previous = signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
  try:
    yield stop
  finally:
    signal.signal(signal.SIGTERM, previous)


def start_state(trainer, checkpointer: Checkpointer, seed: int, resume: bool):
  """(state, iteration) to train from: a fresh state, or with `resume` the latest
  checkpoint's. A checkpoint without env states resumes with every env at a new episode,
  drawn from the seed and the iteration so that each resume draws other episodes, and
  with staggered time-out clocks (`stagger_episodes`); a fresh state has them with
  env.random_episode_start. The restored leaves take the fresh state's placement."""
  from pvp_jax.training import episode_length, stagger_episodes  # noqa: PLC0415

  def staggered(env_state, iteration):
    key = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(seed), iteration), 1)
    first_env = int(trainer.config.seed_offset) * int(trainer.config.num_envs)
    return stagger_episodes(env_state, key, episode_length(trainer.wrapped_env), first_env)

  if not resume:
    state = trainer.init()
    if trainer.config.env.random_episode_start:
      state = state.replace(env_state=staggered(state.env_state, 0))
    return state, 0
  _, meta = checkpointer.metadata()
  if meta.get("env_state", True):
    state, meta = checkpointer.restore(trainer.init())
  else:
    iteration = int(meta["iteration"])
    fresh = trainer.init(jax.random.fold_in(jax.random.PRNGKey(seed), iteration))
    state, meta = checkpointer.restore(fresh.replace(env_state=None))
    state = state.replace(env_state=staggered(fresh.env_state, iteration))
  return state, int(meta["iteration"])


def run(config: ml_collections.ConfigDict, workdir: str | pathlib.Path, *,
        resume: bool = False, progress: bool = True,
        after_first_block: Callable[[], None] | None = None) -> dict[str, Any]:
  """Trains `config` (already resolved) in `workdir`; returns the last iteration's
  seed-mean scalars (its SRL metrics only where it applied the term). With `resume`,
  continues from the latest checkpoint. SIGTERM stops it after the current `log.every`
  block, with a checkpoint and without the DONE file. `after_first_block` is called once
  the first block has run, i.e. compiled (the sweep then compiles its next point). In a
  run of several processes every process calls it with the same config and workdir (a
  shared folder)."""
  from pvp_jax.training import make_trainer, physics_impl  # noqa: PLC0415 (heavy import)

  primary = distributed.is_primary()
  started, clock = time.strftime("%Y-%m-%dT%H:%M:%S"), time.monotonic()
  workdir = pathlib.Path(workdir)
  workdir.mkdir(parents=True, exist_ok=True)
  trainer = make_trainer(config)
  config = config_lib.with_physics_impl(config, physics_impl(trainer.env))
  checkpointer = Checkpointer(workdir, max_to_keep=int(config.checkpoint.keep))
  state, start = start_state(trainer, checkpointer, int(config.seed), resume)
  if primary:
    if resume:
      print(f"[pvp_jax] resumed {workdir} at iteration {start}")
      if start < int(config.num_iterations):   # a finished run given more iterations
        (workdir / DONE_FILE).unlink(missing_ok=True)
    (workdir / CONFIG_FILE).write_text(run_config(config).to_json_best_effort(indent=2))
    (workdir / RUN_INFO_FILE).write_text(json.dumps({
        "pvp_jax_version": pvp_jax.__version__, "git_commit": git_commit(pathlib.Path(
            __file__).parent), "jax_version": jax.__version__,
        "num_processes": jax.process_count(),
        "devices": [str(d) for d in jax.devices()], "argv": sys.argv,
        "started": started}, indent=2))
    logger = RunLogger(workdir, tensorboard=bool(config.log.tensorboard),
                       wandb=bool(config.log.wandb), wandb_project=config.log.wandb_project,
                       wandb_mode=config.log.wandb_mode, run_name=workdir.name,
                       config=config.to_dict(), resume_iteration=start if resume else None)
  else:
    logger = DiscardLogger()
  steps_per_iteration = int(config.num_envs) * int(config.num_steps)  # per seed
  seed_offset = int(config.seed_offset)  # logged seeds are indices among the point's seeds
  total = int(config.num_iterations)
  bar = Progress(total, start, steps_per_iteration * trainer.num_seeds,
                 disable=not (progress and primary))
  chunk = int(config.log.every)
  last: dict[str, float] = {}
  iteration = start
  keep_envs = bool(config.checkpoint.env_state)

  def save_checkpoint():
    checkpointer.save(iteration, state if keep_envs else state.replace(env_state=None),
                      {"iteration": iteration, "env_state": keep_envs,
                       "config": json.loads(config.to_json_best_effort())})
    write_policy(workdir, trainer, state)

  stopped = False
  with contextlib.ExitStack() as cleanup:
    # Out last: a repeated SIGTERM while the checkpoint is still being written only sets it.
    stop = cleanup.enter_context(stop_on_sigterm())
    if primary:   # after the final checkpoint is written
      cleanup.callback(lambda: append_wall_clock(workdir, started, time.monotonic() - clock,
                                                 start, iteration))
    cleanup.callback(checkpointer.close)
    cleanup.callback(logger.close)
    cleanup.callback(bar.close)
    cleanup.enter_context(distributed.failures_as_peer_failure())
    while iteration < total and not stopped:
      n = min(chunk, total - iteration)
      state, metrics = trainer.run(state, n, donate=True)
      metrics = jax.device_get(metrics)
      last = without_idle_srl(
          {k: float(np.nanmean(v[:, -1])) if np.isfinite(v[:, -1]).any() else float("nan")
           for k, v in metrics.items()})
      sps = bar.update(n, iteration + n - 1, last.get("episode/return"))
      for i in range(n):
        for seed in range(trainer.num_seeds):
          scalars = _seed_scalars(metrics, seed, i)
          scalars["env_steps"] = float((iteration + i + 1) * steps_per_iteration)
          scalars["perf/env_steps_per_s"] = sps
          logger.log(iteration + i, scalars, seed=seed_offset + seed)
      iteration += n
      if after_first_block is not None:
        after_first_block()
        after_first_block = None
      stopped = distributed.any_process(stop.is_set())   # every process stops together
      if (iteration % int(config.checkpoint.every) == 0 or iteration == total or stopped):
        save_checkpoint()
    if stopped and iteration < total:
      if primary:
        print(f"[pvp_jax] SIGTERM: stopped at iteration {iteration} with a checkpoint; "
              f"continue with --resume {workdir}", flush=True)
      return last
    if iteration == start:  # no iteration ran (e.g. resumed when done): no policy written yet
      write_policy(workdir, trainer, state)
    checkpointer.wait()   # DONE only once the final checkpoint is on disk
    if primary:
      (workdir / DONE_FILE).write_text(f"{iteration}\n")
    distributed.barrier("pvp_jax: DONE written")
  return last


def compile_run(config: ml_collections.ConfigDict) -> None:
  """Compiles the programs a fresh run of `config` (already resolved) starts with, its
  init and a `log.every` block, into JAX's persistent compilation cache, training
  nothing: a later run of the same config loads them instead of compiling. The sweep
  launcher uses it to compile its next point while a point trains."""
  from pvp_jax.training import make_trainer  # noqa: PLC0415 (heavy import)

  trainer = make_trainer(config)
  trainer.compile(min(int(config.log.every), int(config.num_iterations)), donate=True)


def run_config(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
  """The config as config.json keeps it: distributed.process_id, which differs between
  the processes of one run, unset (a resume takes it from the launch or the scheduler)."""
  config = copy.deepcopy(config)
  with config.unlocked():
    config.distributed.process_id = -1
  return config


def write_policy(workdir: pathlib.Path, trainer, state) -> None:
  """policy.msgpack of seed 0 and, with several seeds, policy_seed<k>.msgpack of each
  other seed (seeds learn at different speeds; each can be evaluated or exported); k is
  the seed's index among the point's seeds (seed_offset + its index in this run).
  Written by process 0: the learner is replicated, so every process holds all of it."""
  if distributed.is_primary():
    state = state.replace(learner=jax.device_get(state.learner))
    offset = int(trainer.config.seed_offset)
    for seed in range(trainer.num_seeds):
      save_policy(workdir / policy_file(offset + seed), trainer, state, seed=seed)


def compilation_cache_folder(path: str | None) -> str | None:
  """The folder of JAX's persistent compilation cache for a `--compilation_cache` value:
  "" turns it off (None); None means JAX_COMPILATION_CACHE_DIR when that is set, else
  DEFAULT_COMPILATION_CACHE."""
  if path is None:
    path = jax.config.jax_compilation_cache_dir or DEFAULT_COMPILATION_CACHE
  return str(pathlib.Path(path).expanduser()) if path else None


def use_compilation_cache(path: str | None) -> None:
  """Applies `compilation_cache_folder(path)` to this process. Call it before the first
  compile: JAX opens the cache once."""
  folder = compilation_cache_folder(path)
  if folder is None:
    jax.config.update("jax_enable_compilation_cache", False)
    return
  pathlib.Path(folder).mkdir(parents=True, exist_ok=True)
  jax.config.update("jax_compilation_cache_dir", folder)


def main(argv: Sequence[str]) -> None:
  from absl import flags, logging  # noqa: PLC0415

  del argv
  logging.set_verbosity(logging.WARNING)  # orbax logs every save at INFO
  flags_ = flags.FLAGS
  try:
    _train(flags_)
  except (config_lib.ConfigError, CheckpointError) as error:
    exit_with_usage_error(PROG, error)
  except distributed.PeerFailure as error:
    # One line, at once: the distributed runtime's shutdown would wait for the dead process.
    print(f"{PROG}: error: {error}", file=sys.stderr, flush=True)
    distributed.exit_now(PEER_FAILURE_EXIT_CODE)


def _train(flags_) -> None:
  """The run the parsed flags ask for; ends with STOPPED_EXIT_CODE if SIGTERM stopped it."""
  config = flags_.config
  use_compilation_cache(flags_.compilation_cache)
  if flags_.compile_only:
    _compile_only(config, flags_)
    return
  if flags_.resume:
    workdir = pathlib.Path(flags_.resume)
    if config is None:
      config = saved_config(workdir)
    _start_processes(config)
    config = config_lib.resolve(config)
    run(config, workdir, resume=has_checkpoint(workdir), progress=not flags_.no_progress)
    _exit_if_stopped(workdir)
    return
  if config is None:
    raise config_lib.ConfigError("--config is required (e.g. --config "
                                 "experiments/velocity.py), or --resume WORKDIR")
  workdir = flags_.workdir or f"runs/{config.env.name}_{config.srl.method}_{int(time.time())}"
  _start_processes(config)
  config = config_lib.resolve(config)
  if has_checkpoint(workdir):
    raise config_lib.ConfigError(f"--workdir {workdir} already holds checkpoints; continue "
                                 f"it with --resume {workdir} or choose another --workdir")
  run(config, workdir, progress=not flags_.no_progress)
  _exit_if_stopped(workdir)


def _compile_only(config: ml_collections.ConfigDict | None, flags_) -> None:
  """--compile_only: a fresh run's programs into the compilation cache, for this one
  process."""
  if config is None or flags_.resume:
    raise config_lib.ConfigError("--compile_only compiles a fresh run's programs; allowed: "
                                 "--config (with overrides), not --resume")
  if compilation_cache_folder(flags_.compilation_cache) is None:
    raise config_lib.ConfigError("--compile_only fills the compilation cache, which "
                                 "--compilation_cache='' turns off; allowed: a folder")
  config_lib.validate_distributed(config)   # as _start_processes checks it for a run
  if distributed.wanted(config.distributed):
    raise config_lib.ConfigError("--compile_only compiles for one process; allowed: a "
                                 "config without 'distributed.*' settings or a scheduler's")
  compile_run(config_lib.resolve(config))


def _start_processes(config: ml_collections.ConfigDict) -> None:
  """Joins the other processes of a multi-process run (config.distributed), before
  anything else starts JAX's backends."""
  config_lib.validate_distributed(config)
  distributed.initialize(config.distributed)


def _exit_if_stopped(workdir: str | pathlib.Path) -> None:
  """A run SIGTERM stopped early exits non-zero, so a scheduler does not take it as done.
  Its checkpoint is on disk, so a later SIGTERM of the same job is ignored rather than
  turning the exit status into a kill by signal."""
  if not is_finished(workdir):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    sys.exit(STOPPED_EXIT_CODE)


def _define_flags(argv: Sequence[str]):
  """The CLI's flags. With `--resume DIR` and no `--config`, `--config.KEY=VALUE`
  overrides apply to the run's saved config (e.g. more iterations), type-checked as an
  experiment file's are."""
  from absl import flags  # noqa: PLC0415
  from ml_collections import config_flags  # noqa: PLC0415
  resumed = _resumed_without_config(argv)
  if resumed is not None and (pathlib.Path(resumed) / CONFIG_FILE).exists():
    saved = saved_config(resumed)
    _check_override_keys(saved, _config_arguments(argv)[1])  # config_flags applies them here
    config_flags.DEFINE_config_dict("config", saved, "the resumed run's saved config",
                                    lock_config=True)
  else:
    config_flags.DEFINE_config_file("config", None,
                                    "experiment config file (experiments/*.py)",
                                    lock_config=True)
  flags.DEFINE_string("workdir", None, "run folder (default runs/<task>_<method>_<time>)")
  flags.DEFINE_string("resume", None, "continue the run in this folder from its last checkpoint")
  flags.DEFINE_bool("no_progress", False, "no progress bar")
  flags.DEFINE_bool("compile_only", False, "compile the run's programs into the compilation "
                    "cache and exit, training nothing (with --config, not --resume)")
  flags.DEFINE_string("compilation_cache", None,
                      "folder of JAX's persistent compilation cache; empty turns it off "
                      f"(default: $JAX_COMPILATION_CACHE_DIR, else {DEFAULT_COMPILATION_CACHE})")


def _flag_value(argv: Sequence[str], flag: str) -> str | None:
  """The value of `--flag=V` or `--flag V` as written in `argv` (the last one)."""
  found = None
  for i, arg in enumerate(argv):
    name, has_value, value = arg.lstrip("-").partition("=")
    if arg.startswith("-") and name == flag:
      found = value if has_value else (argv[i + 1] if i + 1 < len(argv) else None)
  return found


def _resumed_without_config(argv: Sequence[str]) -> str | None:
  """DIR of `--resume DIR` as written, when `argv` names no `--config`: the run whose
  saved config `--config.KEY` overrides apply to."""
  return _flag_value(argv, "resume") if _flag_value(argv, "config") is None else None


def _config_arguments(argv: Sequence[str]) -> tuple[str | None, list[str]]:
  """The experiment file and the override keys as written in `argv`."""
  keys = [arg.lstrip("-").partition("=")[0][len("config."):] for arg in argv
          if arg.startswith("-") and arg.lstrip("-").startswith("config.")]
  return _flag_value(argv, "config"), keys


def _config_file(path: str) -> pathlib.Path | None:
  """The experiment file a `--config` value names (config_flags also takes
  'file.py:argument'); None when there is no such file."""
  return next((pathlib.Path(p) for p in (path, path.split(":", 1)[0])
               if pathlib.Path(p).is_file()), None)


def _parse_flags(argv: list[str]) -> list[str]:
  """absl's flag parsing, except that a flag error ends the CLI as every user input error
  does (`exit_with_usage_error`: one line, no usage text), an override of a key the
  config lacks names the key and the keys allowed there (ml_collections raises a bare
  AttributeError or KeyError), a missing experiment file (or a resumed folder without
  the saved config its overrides apply to) is named before config_flags fails on it, and
  a help request exits 0 (absl's help flags exit 1)."""
  from absl import flags  # noqa: PLC0415
  path, keys = _config_arguments(argv)
  config_file = None if path is None else _config_file(path)
  if path is not None and config_file is None:
    exit_with_usage_error(PROG, f"--config {path}: config file does not exist")
  resumed = _resumed_without_config(argv)
  if resumed is not None and keys and not (pathlib.Path(resumed) / CONFIG_FILE).exists():
    exit_with_usage_error(PROG, f"--resume {resumed}: no {CONFIG_FILE} there, so no saved "
                          "config for the --config.KEY overrides; is it a run folder?")
  try:
    return flags.FLAGS(argv)
  except SystemExit as stop:  # only absl's help flags exit while flags are parsed
    if stop.code == 1:
      sys.exit(0)
    raise
  except flags.Error as error:
    exit_with_usage_error(PROG, error)
  except (AttributeError, KeyError):
    if config_file is None:
      raise
    _check_override_keys(load_config_file(config_file), keys)
    raise


def _check_override_keys(config: ml_collections.ConfigDict, keys: Sequence[str]) -> None:
  for key in keys:
    try:
      _parent_and_leaf(config, key)
    except config_lib.ConfigError as error:
      exit_with_usage_error(PROG, f"--config.{key}: {error}")


if __name__ == "__main__":
  from absl import app  # noqa: PLC0415
  _define_flags(sys.argv)
  app.run(main, flags_parser=_parse_flags)
