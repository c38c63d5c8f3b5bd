"""Throughput benchmark: physics-only, env-only, rollout-only, update-only and
full-training env steps/s.

    python -m pvp_jax.bench --config experiments/velocity.py --num-envs 1024,4096,16384 \\
        --methods none,pvp,simsiam,spr,vae [--set env.overrides.sim_dt=0.002] \\
        [--out bench.json]

For every env count: physics-only (the vmapped MJX substeps of one control step, no
observation or reward), env-only (the wrapped env step: physics, observations, rewards,
domain randomisation, resets), rollout-only (policy inference + env steps, the
training rollout without the update); per SRL method, update-only (GAE + PPO/SRL
epochs on a synthetic rollout of the real shapes: the learner alone) and full training
(rollout + update); the compile time of every row (first call minus a timed one) and
the process's peak device memory so far. Physics-only and env-only apply Gaussian
actions of the initial policy's std (`--actions random`, the default): MJX's solver
stops early once every env has converged, so zero actions on a resting robot
(`--actions zero`) flatter the physics.
Rows run one seed unless `num_seeds` is set (`--set num_seeds=3` or in a variant): then the
seeds run vmapped as a training run's do, and every rate is summed over them.
A training call runs `--iterations` train steps, by default the SRL interval (so that
with `srl.interval` T > 1 each call holds one SRL iteration: the amortised cost).
Every number is the median of `--repeats` timed calls after two warm-up calls; with
`--rounds N`, update-only and training rows are re-timed in turn N - 1 more times after
all rows ran (the compiled programs stay alive), and each reports the median of its rounds:
a row's place in the process order then no longer favours it.
`--profile DIR` traces one more call of every update-only and training row with the
JAX profiler and adds the trace's summary to the row (busy time and top events per
trace line; on a GPU: per stream and per XLA op), so the JSON says where the time goes
without the trace files.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import itertools
import json
import math
import os
import statistics
import sys
import time
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp

from pvp_jax import sweep, train
from pvp_jax.config import ConfigError

STAGES = ("physics", "env", "rollout", "update", "train")  # the row kinds --skip names
PROG = "python -m pvp_jax.bench"


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
  """(compile seconds: the first call's time minus the median; median seconds of
  `repeats` calls after a second warm-up call). `fn()` must block."""
  t = time.perf_counter()
  fn()
  first = time.perf_counter() - t
  fn()
  median = statistics.median(_durations(fn, repeats))
  return first - median, median


def _durations(fn: Callable[[], Any], repeats: int) -> list[float]:
  times = []
  for _ in range(repeats):
    t = time.perf_counter()
    fn()
    times.append(time.perf_counter() - t)
  return times


KERNEL_CLASSES = (  # (class, test on an XLA:GPU kernel name), first match wins
    ("cublas_gemm", lambda n: "gemm" in n and (n.startswith("sm") or "xmma" in n
                                                or "cutlass" in n)),
    ("triton_gemm", lambda n: n.startswith(("gemm_fusion", "triton_gemm"))),
    ("reduce_fusion", lambda n: n.startswith("input_") and "reduce" in n),
    ("loop_fusion", lambda n: n.startswith("loop_")),
)


def kernel_class(name: str) -> str:
  """The kind of GPU kernel an XLA kernel name stands for ('other' when none fits)."""
  return next((cls for cls, test in KERNEL_CLASSES if test(name)), "other")


def summarize_trace(path: str, top: int = 12) -> dict:
  """A perfetto trace (JSON) -> {"process/thread": {"span_ms", "busy_ms", "events",
  "top": [[name, total_ms, count], ...], "classes": {kernel class: total_ms}}}, busiest
  line first. span_ms runs from the line's first event to its last, busy_ms is the union
  of its events: on a GPU stream, busy well under span means the time goes to launch
  gaps and host syncs, not kernels. The classes (see `kernel_class`) tell GEMMs from
  memory-bound fusions on a GPU stream."""
  with gzip.open(path, "rt") as f:
    events = json.load(f)["traceEvents"]
  names = {}
  for e in events:
    if e.get("ph") == "M" and e.get("name") in ("process_name", "thread_name"):
      names[(e["pid"], e.get("tid") if e["name"] == "thread_name" else None)] = e["args"]["name"]
  spans = [e for e in events if e.get("ph") == "X" and "dur" in e]
  by_line = collections.defaultdict(list)
  for e in spans:
    by_line[(e["pid"], e.get("tid"))].append(e)
  lines = {}
  for (pid, tid), line in by_line.items():
    total, count = collections.Counter(), collections.Counter()
    for e in line:
      total[e["name"]] += e["dur"]
      count[e["name"]] += 1
    label = f"{names.get((pid, None), pid)}/{names.get((pid, tid), tid)}"
    span = max(e["ts"] + e["dur"] for e in line) - min(e["ts"] for e in line)
    classes = collections.Counter()
    for n, t in total.items():
      classes[kernel_class(n)] += t / 1e3
    lines[label] = {"span_ms": span / 1e3, "busy_ms": _union_length(line) / 1e3,
                    "events": len(line),
                    "top": [[n, t / 1e3, count[n]] for n, t in total.most_common(top)],
                    "classes": dict(classes.most_common())}
  return dict(sorted(lines.items(), key=lambda kv: -kv[1]["busy_ms"]))


def _union_length(events) -> float:
  """Length of the union of [ts, ts + dur) over events (nested host spans overlap)."""
  length, reach = 0.0, -float("inf")
  for e in sorted(events, key=lambda e: e["ts"]):
    lo, hi = max(e["ts"], reach), e["ts"] + e["dur"]
    if hi > lo:
      length += hi - lo
    reach = max(reach, hi)
  return length


def _profiled(call: Callable[[], Any], log_dir: str) -> dict:
  """Summary of one `call()` traced by the JAX profiler into `log_dir`; {"error": ...}
  when tracing fails (e.g. no CUPTI on a GPU machine), so the row keeps its timings."""
  try:
    with jax.profiler.trace(log_dir, create_perfetto_trace=True):
      call()
    traces = glob.glob(os.path.join(log_dir, "plugins", "profile", "*",
                                    "perfetto_trace.json.gz"))
    return summarize_trace(max(traces, key=os.path.getmtime))
  except Exception as e:  # noqa: BLE001 - a failed trace must not lose the measured row
    return {"error": f"{type(e).__name__}: {e}"}


def _actions(key, shape, std: float | None):
  """The benchmark's actions: N(0, std^2) (an untrained policy's), zeros if std is None."""
  return jnp.zeros(shape) if std is None else std * jax.random.normal(key, shape)


def _peak_memory_gb() -> float | None:
  stats = jax.local_devices()[0].memory_stats() or {}
  peak = stats.get("peak_bytes_in_use")
  return None if peak is None else peak / 2**30


def _scan_rate(step: Callable[[Any, jax.Array], Any], state, ready: Callable[[Any], Any],
               num_envs: int, steps: int, repeats: int) -> tuple[float, float]:
  """(env steps/s, compile s) of `steps` env steps `state = step(state, key)` in one jitted
  scan, each timed call going on from the last one's state."""
  @jax.jit
  def run(c, key):
    return jax.lax.scan(lambda c, k: (step(c, k), None), c, jax.random.split(key, steps))[0]

  box = {"state": state, "key": jax.random.PRNGKey(1)}

  def call():
    box["key"], key = jax.random.split(box["key"])
    box["state"] = run(box["state"], key)
    jax.block_until_ready(ready(box["state"]))
  compile_s, median = _timed(call, repeats)
  return num_envs * steps / median, compile_s


def physics_only(env, num_envs: int, repeats: int, action_std: float | None,
                 steps: int = 20) -> tuple[float, float] | None:
  """(env steps/s, compile s) of the bare MJX physics: the env's `simulate` (n_substeps
  mjx.step) per env step with the actuator targets of random actions; None for an env
  without MJX."""
  if not all(hasattr(env, a) for a in ("simulate", "ctrl_from_action")):
    return None
  if hasattr(env, "for_batch"):
    env = env.for_batch(num_envs)
  reset_state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), num_envs))
  simulate = jax.vmap(env.simulate)
  shape = (num_envs, env.action_size)

  def step(d, key):
    return simulate(d.replace(ctrl=env.ctrl_from_action(_actions(key, shape, action_std))))
  return _scan_rate(step, reset_state.pipeline_state, lambda d: d.qpos, num_envs, steps,
                    repeats)


def env_only(trainer, state, repeats: int, action_std: float | None,
             steps: int = 20) -> tuple[float, float]:
  env = trainer.wrapped_env
  n = trainer.num_seeds * trainer.num_envs
  shape = (n, trainer.env.action_size)
  return _scan_rate(lambda s, key: env.step(s, _actions(key, shape, action_std)),
                    state.env_state, lambda s: s.reward, n, steps, repeats)


def rollout_only(trainer, state, repeats: int) -> tuple[float, float]:
  run = jax.jit(lambda s: trainer.rollout(s)[1])
  box = {"e": state}

  def call():
    env_state = run(box["e"])
    box["e"] = box["e"].replace(env_state=env_state)
    jax.block_until_ready(env_state.reward)
  compile_s, median = _timed(call, repeats)
  return trainer.num_seeds * trainer.num_envs * trainer.config.num_steps / median, compile_s


def update_only(trainer, state, repeats: int,
                profile_dir: str | None = None) -> tuple[float, float, dict | None, Callable]:
  """(env steps/s learned from, compile s, trace summary, re-timer) of the update alone
  (GAE, epochs x minibatches, the SRL loss) on a synthetic rollout of the real shapes: the
  learner's cost without the env, so the methods compare on it directly and no env
  program is compiled. The trace summary (of one more call) only with `profile_dir`;
  the re-timer returns the env steps/s of `repeats` more timed calls."""
  shapes = jax.eval_shape(trainer.rollout, state)[2:]
  keys = iter(jax.random.split(jax.random.PRNGKey(2), len(jax.tree.leaves(shapes))))

  def synthetic(path, leaf):
    key = next(keys)
    names = {getattr(p, "key", None) for p in path}
    if not jnp.issubdtype(leaf.dtype, jnp.floating) or names & {"done", "truncation"}:
      return jnp.zeros(leaf.shape, leaf.dtype)
    return jax.random.normal(key, leaf.shape, leaf.dtype)
  traj, last_obs = jax.tree_util.tree_map_with_path(synthetic, shapes)
  def learner_update(learner):  # named: XLA's dumps call its module jit_learner_update
    return trainer.update(state, learner, traj, last_obs)[0]
  run = jax.jit(learner_update)
  box = {"l": state.learner}

  def call():
    box["l"] = run(box["l"])
    jax.block_until_ready(box["l"].lr)
  steps = trainer.num_seeds * trainer.num_envs * trainer.config.num_steps
  return _measured(call, repeats, steps, profile_dir)


def training(trainer, state, repeats: int, iterations: int,
             profile_dir: str | None = None) -> tuple[float, float, dict | None, Callable]:
  """As `update_only`, for `iterations` train steps per call. The state is donated, as in
  the CLI."""
  box = {"s": state}

  def call():
    box["s"], _ = trainer.run(box["s"], iterations, donate=True)
    jax.block_until_ready(box["s"].iteration)
  steps = trainer.num_seeds * trainer.num_envs * trainer.config.num_steps * iterations
  return _measured(call, repeats, steps, profile_dir)


def _measured(call: Callable[[], Any], repeats: int, steps: int, profile_dir: str | None):
  """(steps/s, compile s, trace summary or None, re-timer) of a blocking `call`."""
  compile_s, median = _timed(call, repeats)
  profile = _profiled(call, profile_dir) if profile_dir else None

  def retime() -> float:
    return steps / statistics.median(_durations(call, repeats))
  return steps / median, compile_s, profile, retime


def main(argv: Sequence[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--config", default="experiments/velocity.py")
  parser.add_argument("--num-envs", default="1024,4096,16384")
  parser.add_argument("--methods", default="none,pvp,simsiam,spr,vae",
                      help="SRL methods for the full-training rows ('' skips training)")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  parser.add_argument("--variant", action="append", default=[], metavar="'NAME KEY=VALUE ...'",
                      help="a named set of extra overrides (repeatable): every variant is "
                           "measured in this process, on top of --set")
  parser.add_argument("--repeats", type=int, default=5)
  parser.add_argument("--iterations", type=int, default=None,
                      help="train steps per timed call, a multiple of srl.interval so that "
                           "every call holds the same share of SRL iterations (default: "
                           "the SRL rows' interval, their lcm; every row runs it)")
  parser.add_argument("--rounds", type=int, default=1,
                      help="update-only and training rows: after all rows, re-time every "
                           "row in turn, rounds - 1 more times; a row's number is the median "
                           "of its rounds (rows compare under the same conditions)")
  parser.add_argument("--skip", default="",
                      help=f"comma list of {','.join(STAGES)} to skip")
  parser.add_argument("--actions", default="random", choices=("random", "zero"),
                      help="physics-only and env-only actions: N(0, network.init_std^2) or 0")
  parser.add_argument("--out", default=None, help="JSON output path")
  parser.add_argument("--profile", default=None, metavar="DIR",
                      help="trace one more update-only and training call per row into DIR; "
                           "the rows get the traces' summaries (update_profile, train_profile)")
  args = parser.parse_args(argv)
  methods = [m for m in args.methods.split(",") if m]
  skip = set(filter(None, args.skip.split(",")))
  try:
    if not skip <= set(STAGES):
      raise ConfigError(f"--skip {args.skip!r}: allowed: a comma list of {', '.join(STAGES)}")
    for flag in ("rounds", "repeats", "iterations"):
      if getattr(args, flag) is not None and getattr(args, flag) < 1:
        raise ConfigError(f"--{flag} got {getattr(args, flag)}; allowed: an integer >= 1")
    overrides = _assignments(args.set, "--set")
    variants = [_variant(v) for v in args.variant] or [("base", {})]
    env_counts = _env_counts(args.num_envs)
    # Every row's config is loaded before the first compile, so a typo in the last
    # variant does not cost the device time of the rows before it.
    configs = {}
    for (name, extra), num_envs, method in itertools.product(variants, env_counts,
                                                             methods or ["none"]):
      try:
        configs[name, num_envs, method] = train.load_config(
            args.config, {"num_seeds": 1, **overrides, **extra, "num_envs": num_envs,
                          "srl.method": method})
      except ConfigError as e:
        raise ConfigError(f"variant {name}, {num_envs} envs, method {method!r}: "
                          f"{e}") from e
    intervals = {key: int(c.srl.interval) for key, c in configs.items() if key[2] != "none"}
    if args.iterations is None:
      args.iterations = math.lcm(*intervals.values()) if intervals else 1
    for (name, num_envs, method), interval in intervals.items():
      if "train" not in skip and args.iterations % interval:
        # else the timed calls would hold a varying share of SRL iterations
        raise ConfigError(f"variant {name}, {num_envs} envs, method {method!r}: --iterations "
                          f"{args.iterations} with config key 'srl.interval' {interval}: a "
                          f"timed call must hold whole intervals; allowed: a multiple of "
                          f"{interval}")
  except ConfigError as e:
    train.exit_with_usage_error(PROG, e)
  from pvp_jax.training import make_trainer, physics_impl  # noqa: PLC0415

  rows, retimers = [], []  # retimers: (row, key, re-timer) for the rounds
  result = {"device": str(jax.devices()[0]), "device_kind": jax.devices()[0].device_kind,
            "jax": jax.__version__, "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "config": args.config, "overrides": overrides, "iterations": args.iterations,
            "actions": args.actions, "variants": dict(variants),
            "date": time.strftime("%Y-%m-%d"), "argv": sys.argv, "rows": rows}
  for (name, _), num_envs in itertools.product(variants, env_counts):
    for i, method in enumerate(methods or ["none"]):
      config = configs[name, num_envs, method]
      trainer = make_trainer(config)
      std = float(config.network.init_std) if args.actions == "random" else None
      row = {"variant": name, "num_envs": num_envs, "method": method,
             "task": config.env.name, "substeps": int(getattr(trainer.env, "n_substeps", 0)),
             "physics_impl": physics_impl(trainer.env)}
      if i == 0 and "physics" not in skip:
        physics = physics_only(trainer.env, num_envs, args.repeats, std)
        if physics is not None:
          row["physics_sps"], row["physics_compile_s"] = physics
      needs_state = (i == 0 and not {"env", "rollout"} <= skip) or methods
      state = trainer.init() if needs_state else None
      if i == 0 and "env" not in skip:
        row["env_sps"], row["env_compile_s"] = env_only(trainer, state, args.repeats, std)
      if i == 0 and "rollout" not in skip:
        row["rollout_sps"], row["rollout_compile_s"] = rollout_only(trainer, state, args.repeats)
      trace_dir = f"{args.profile}/{name}_{num_envs}_{method}_" if args.profile else None
      if methods and "update" not in skip:
        row["update_sps"], row["update_compile_s"], profile, retime = update_only(
            trainer, state, args.repeats, trace_dir and trace_dir + "update")
        retimers.append((row, "update_sps", retime))
        if profile:
          row["update_profile"] = profile
      if methods and "train" not in skip:
        row["train_sps"], row["compile_s"], profile, retime = training(
            trainer, state, args.repeats, args.iterations, trace_dir and trace_dir + "train")
        retimers.append((row, "train_sps", retime))
        if profile:
          row["train_profile"] = profile
      row["peak_mem_gb"] = _peak_memory_gb()
      rows.append(row)
      print(json.dumps({k: v for k, v in row.items() if not k.endswith("_profile")}), flush=True)
      for kind in ("update", "train"):
        if f"{kind}_profile" in row:
          _print_profile(kind, row[f"{kind}_profile"])
      _write(result, args.out)
      if args.rounds == 1:
        del trainer, state
        retimers.clear()   # frees the compiled programs and states
  _rounds(retimers, args.rounds, result, args.out)

  cols = ["variant", "num_envs", "method", "physics_sps", "env_sps", "rollout_sps",
          "update_sps", "train_sps", "compile_s", "peak_mem_gb"]
  print("| " + " | ".join(cols) + " |")
  print("|" + "---|" * len(cols))
  for row in rows:
    print("| " + " | ".join(_fmt(row.get(c)) for c in cols) + " |")
  return 0


def _rounds(retimers, rounds: int, result: dict, out: str | None) -> None:
  """Rounds 2..`rounds` of the update-only and training rows, in row order; each row gets
  `<key>_rounds` (one median per round) and `<key>` becomes their median."""
  for row, key, _ in retimers:
    row[key + "_rounds"] = [row[key]]
  for _ in range(rounds - 1):
    for row, key, retime in retimers:
      row[key + "_rounds"].append(retime())
      row[key] = statistics.median(row[key + "_rounds"])
    _write(result, out)
  for row, key, _ in retimers:
    print(f"{row['variant']} {row['num_envs']} {row['method']} {key} rounds: "
          + ", ".join(f"{v:,.0f}" for v in row[key + "_rounds"]), flush=True)


def _write(result: dict, out: str | None) -> None:
  """After every row and round: a run stopped by a time limit keeps what it measured."""
  if out:
    with open(out, "w") as f:
      json.dump(result, f, indent=1)


def _assignments(items: Sequence[str], flag: str) -> dict[str, Any]:
  return {k: sweep.parse_value(v) for k, v in (sweep.parse_assignment(s, flag) for s in items)}


def _env_counts(text: str) -> list[int]:
  try:
    counts = [int(n) for n in text.split(",")]
  except ValueError:
    counts = []
  if not counts or min(counts) < 1:
    raise ConfigError(f"--num-envs {text!r}: allowed: a comma list of integers >= 1, "
                      "e.g. 1024,4096")
  return counts


def _variant(text: str) -> tuple[str, dict[str, Any]]:
  """'NAME KEY=VALUE ...' -> (NAME, overrides)."""
  name, *items = text.split() or [""]
  if not name or "=" in name:
    raise ConfigError(f"--variant {text!r}: starts with a name, then KEY=VALUE items; "
                      "e.g. --variant 'dt005 env.overrides.sim_dt=0.005'")
  return name, _assignments(items, f"--variant {name}")


def _print_profile(kind: str, profile: dict, lines: int = 4, events: int = 5) -> None:
  if "error" in profile:
    print(f"  {kind} trace failed: {profile['error']}")
    return
  print(f"  {kind} trace, busiest lines:")
  for label, line in list(profile.items())[:lines]:
    top = "; ".join(f"{n[:60]} {t:.2f} ms x{c}" for n, t, c in line["top"][:events])
    classes = ", ".join(f"{c} {t:.1f}" for c, t in line["classes"].items())
    print(f"    {label}: busy {line['busy_ms']:.1f} of {line['span_ms']:.1f} ms, "
          f"{line['events']} events | {top}\n      ms per kernel class: {classes}")


def _fmt(v) -> str:
  if v is None:
    return ""
  if isinstance(v, float):
    return f"{v:,.0f}" if v >= 100 else f"{v:.2f}"
  return str(v)


if __name__ == "__main__":
  sys.exit(main())
