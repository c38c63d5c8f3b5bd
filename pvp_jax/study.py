"""The paper's study as named sweeps: each question is a grid over one task's experiment,
every point trained for the same env-step budget with its seeds vmapped.

    python -m pvp_jax.study methods --task velocity --seeds 3 --env-steps 5e8 --workdir runs/study
    python -m pvp_jax.plot runs/study/methods_velocity --terms --baseline srl.method=none

`--only KEY=V1,V2` runs part of a question first, e.g. `--only srl.method=none,pvp --only
srl.interval=50`; its points keep the names they have in the whole question, so running
the whole question later trains only the points still missing.

A question runs through the sweep launcher (`pvp_jax.sweep`), so an interrupted study
continues where it stopped when the same command is run again, finished points are
skipped, and `--jobs N` spreads points over N GPUs. A point that another question of the
same task and --workdir has already trained (the interval question's T = 1 and T = 50
are points of methods; tsd's PPO and PvP too) is not trained again: its folder links to
that run. `--dry-run` prints the points and their iteration counts without training.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
from typing import NamedTuple, Sequence

from pvp_jax import sweep, train
from pvp_jax.config import ConfigError, overrides_name, trains_the_same

PROG = "python -m pvp_jax.study"
EXPERIMENTS = pathlib.Path(__file__).resolve().parent.parent / "experiments"
SRL_METHODS = "pvp,simsiam,vae,spr"

TASKS = {
    "velocity": "velocity.py",
    "velocity_rough": "velocity_rough.py",
    "mimic": "mimic.py",
    "g1_velocity": "g1_velocity.py",
    "g1_mimic": "g1_mimic.py",
    "pointmass": "pointmass.py",   # a cheap check of a study's plumbing
}


class Question(NamedTuple):
  about: str
  grid: tuple[str, ...]
  sets: tuple[str, ...] = ()


QUESTIONS = {
    # Q1 at the paper's synchronized updates (T = 1) and at the experiments' T = 50.
    "methods": Question("PPO against each SRL method", (f"srl.method=none,{SRL_METHODS}",
                                                       "srl.interval=1,50")),
    "interval": Question("the SRL interval T (Q2)", (f"srl.method={SRL_METHODS}",
                                                     "srl.interval=1,50,100")),
    "proportion": Question("the SRL loss's share of each minibatch (Q3)",
                           (f"srl.method={SRL_METHODS}", "srl.data_proportion=0.1,0.5,1.0")),
    "encoder": Question("SRL on the policy encoder or the value encoder (Q4)",
                        (f"srl.method={SRL_METHODS}", "srl.target_encoder=policy,value")),
    "lambda": Question("PvP's weight lambda", ("srl.coef=0.1,0.5,1.0",), ("srl.method=pvp",)),
    "pvp": Question("PPO against PvP alone (e.g. the rough-terrain row)",
                    ("srl.method=none,pvp",)),
    "tsd": Question("teacher-student distillation against PPO and PvP",
                    ("srl.method=none,pvp,tsd",)),
    "critic": Question("the privileged critic against a proprioceptive-only one",
                       ("symmetric_critic=False,True", "srl.method=none,pvp")),
}


def question_grid(question: str, only: Sequence[str]) -> list[str]:
  """The question's grid entries, each axis named by `only` cut to the values given."""
  grid = list(QUESTIONS[question].grid)
  axes = [sweep.parse_assignment(entry, "--grid")[0] for entry in grid]
  for entry in only:
    key, values = sweep.parse_assignment(entry, "--only")
    if key not in axes:
      raise ConfigError(f"--only {entry!r}: {key!r} is not an axis of {question!r}; "
                        f"allowed: {', '.join(axes)}")
    grid[axes.index(key)] = f"{key}={values}"
  return grid


def question_folder(question: str, args: argparse.Namespace) -> pathlib.Path:
  """The sweep folder of `question` on args.task: WORKDIR/<question>_<task>."""
  return args.workdir / f"{question}_{args.task}"


def sweep_args(question: str, args: argparse.Namespace) -> list[str]:
  q = QUESTIONS[question]
  out = ["--config", str(EXPERIMENTS / TASKS[args.task]),
         "--workdir", str(question_folder(question, args)),
         "--seeds", str(args.seeds), "--env-steps", str(args.env_steps),
         "--jobs", str(args.jobs), "--compile-ahead", args.compile_ahead]
  for entry in question_grid(question, args.only):
    out += ["--grid", entry]
  for entry in (*q.sets, *args.set):
    out += ["--set", entry]
  if args.compilation_cache is not None:
    out += ["--compilation_cache", args.compilation_cache]
  return out


def trained_elsewhere(question: str, args: argparse.Namespace,
                      parsed: argparse.Namespace) -> dict[pathlib.Path, pathlib.Path]:
  """{this question's point folder: the finished run of another question of the task
  under args.workdir that trains the same} for the points with no folder of their own,
  their configs resolved from `parsed` (the question's sweep arguments) as they would run
  on this machine."""
  others = [question_folder(q, args) for q in QUESTIONS if q != question]
  runs = [run for folder in others if folder.is_dir() for run in sorted(folder.iterdir())
          if train.is_finished(run) and not run.is_symlink()]
  if not runs:
    return {}
  points, configs, _, _ = sweep.checked_points(parsed)
  found = {}
  for point, config in zip(points, configs):
    folder = question_folder(question, args) / overrides_name(point)
    if folder.exists() or folder.is_symlink():
      continue
    here = sweep.as_saved(config)
    same = [run for run in runs if trains_the_same(train.saved_config(run), here)]
    if same:
      found[folder] = same[0]
  return found


def link_trained_elsewhere(found: dict[pathlib.Path, pathlib.Path]) -> None:
  """Links each folder to its run (a relative link, so the study folder can move)."""
  for folder, run in found.items():
    folder.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(os.path.relpath(run, folder.parent), folder, target_is_directory=True)
    print(f"[study] {folder.parent.name}/{folder.name}: the same run as "
          f"{run.parent.name}/{run.name}, linked", flush=True)


def build_parser() -> argparse.ArgumentParser:
  parser = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("question", choices=sorted(QUESTIONS),
                      help="; ".join(f"{k}: {q.about}" for k, q in QUESTIONS.items()))
  parser.add_argument("--task", default="velocity", choices=sorted(TASKS))
  parser.add_argument("--workdir", type=pathlib.Path, default=pathlib.Path("runs/study"),
                      help="each question's sweep goes to WORKDIR/<question>_<task>")
  parser.add_argument("--seeds", type=int, default=3, help="seeds per point (vmapped)")
  parser.add_argument("--env-steps", type=float, default=5e8, metavar="N",
                      help="env steps per seed and point")
  parser.add_argument("--only", action="append", default=[], metavar="KEY=V1,V2",
                      help="run only these values of one of the question's axes")
  parser.add_argument("--jobs", type=int, default=1, help="points at once, one per GPU")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="override applied to every point")
  parser.add_argument("--compilation_cache", default=None, metavar="DIR")
  parser.add_argument("--compile-ahead", choices=sweep.COMPILE_AHEAD_MODES, default="auto",
                      help="the sweep's: compile the next point while one trains (auto: "
                      "with --jobs 1 on a GPU)")
  parser.add_argument("--dry-run", action="store_true",
                      help="print the points and their iteration counts on a GPU, train "
                      "nothing")
  return parser


def main(argv: Sequence[str] | None = None) -> int:
  args = build_parser().parse_args(argv)
  try:
    forwarded = sweep_args(args.question, args)
  except ConfigError as e:
    train.exit_with_usage_error(PROG, e)
  try:
    parsed = sweep.build_parser().parse_args(forwarded)
    found = trained_elsewhere(args.question, args, parsed)
    if args.dry_run:
      points, configs, _, same_runs = sweep.checked_points(parsed, backend="gpu")
  except ConfigError as e:
    train.exit_with_usage_error(PROG, e)
  if not args.dry_run:
    link_trained_elsewhere(found)
    return sweep.main(forwarded)
  print(f"{PROG} {args.question} --task {args.task}: {QUESTIONS[args.question].about}")
  print(f"{sweep.PROG} {' '.join(forwarded)}")
  print("on a GPU (a run without one is shrunk: config.cpu_fallback):")
  for point, config in zip(points, configs):
    steps = config.num_iterations * config.num_envs * config.num_steps
    print(f"  {overrides_name(point)}: {config.num_iterations} iterations, "
          f"{steps / 1e6:.1f}M env steps x {config.num_seeds} seeds")
  for line in same_runs:
    print(f"  {line}")
  for folder, run in found.items():
    print(f"  {folder.name}: the same run as {run.parent.name}/{run.name}, which has "
          "finished: linked, not trained")
  total = sum(c.num_iterations * c.num_envs * c.num_steps * c.num_seeds
              for point, c in zip(points, configs)
              if question_folder(args.question, args) / overrides_name(point) not in found)
  print(f"{len(points)} points, {total / 1e9:.2f}B env steps to train")
  return 0


if __name__ == "__main__":
  sys.exit(main())
