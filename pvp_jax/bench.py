"""Throughput benchmark: physics-only, rollout-only and full-training env steps/s.

    python -m pvp_jax.bench --config experiments/velocity.py --num-envs 1024,4096,16384 \\
        --methods none,pvp,simsiam,spr,vae [--set env.overrides.sim_dt=0.005] \\
        [--out bench.json]

For every env count: physics-only (the vmapped MJX substeps of one control step, no
observation or reward), env-only (the wrapped env step with zero actions: physics,
observations, rewards, resets), rollout-only (policy inference + env steps, the
training rollout without the update), and full training (rollout + GAE + PPO/SRL
update) per SRL method; compile time of the training step and peak device memory.
Every number is the median of `--repeats` timed calls after two warm-up calls.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp

from pvp_jax import sweep, train


def _timed(fn: Callable[[], Any], repeats: int) -> float:
  """Median seconds of `fn()` (which must block) after two warm-up calls."""
  fn()
  fn()
  times = []
  for _ in range(repeats):
    t = time.perf_counter()
    fn()
    times.append(time.perf_counter() - t)
  return statistics.median(times)


def _peak_memory_gb() -> float | None:
  stats = jax.local_devices()[0].memory_stats() or {}
  peak = stats.get("peak_bytes_in_use")
  return None if peak is None else peak / 2**30


def physics_only(env, num_envs: int, repeats: int, steps: int = 20) -> float | None:
  """Env steps/s of the bare MJX physics (n_substeps mjx.step per env step); None for
  an env without an MJX model."""
  from mujoco import mjx  # noqa: PLC0415
  if not hasattr(env, "sys") or not hasattr(env, "n_substeps"):
    return None
  model = env.sys
  reset_state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), num_envs))
  data = reset_state.pipeline_state
  substeps = int(env.n_substeps)

  @jax.jit
  def run(d):
    def body(d, _):
      d = jax.lax.fori_loop(0, substeps, lambda _, x: jax.vmap(mjx.step, (None, 0))(model, x), d)
      return d, None
    return jax.lax.scan(body, d, None, length=steps)[0]

  box = {"d": data}

  def call():
    box["d"] = run(box["d"])
    jax.block_until_ready(box["d"].qpos)
  return num_envs * steps / _timed(call, repeats)


def env_only(trainer, state, repeats: int, steps: int = 20) -> float:
  env = trainer.wrapped_env
  n = trainer.num_seeds * trainer.num_envs
  action = jnp.zeros((n, trainer.env.action_size))

  @jax.jit
  def run(s):
    return jax.lax.scan(lambda s, _: (env.step(s, action), None), s, None, length=steps)[0]

  box = {"s": state.env_state}

  def call():
    box["s"] = run(box["s"])
    jax.block_until_ready(box["s"].reward)
  return n * steps / _timed(call, repeats)


def rollout_only(trainer, state, repeats: int) -> float:
  run = jax.jit(lambda s: trainer.rollout(s)[1])
  box = {"e": state}

  def call():
    env_state = run(box["e"])
    box["e"] = box["e"].replace(env_state=env_state)
    jax.block_until_ready(env_state.reward)
  return trainer.num_seeds * trainer.num_envs * trainer.config.num_steps / _timed(call, repeats)


def training(trainer, state, repeats: int, iterations: int) -> tuple[float, float]:
  """(env steps/s of `iterations` train steps per call, compile seconds)."""
  t = time.perf_counter()
  state, _ = trainer.run(state, iterations)
  jax.block_until_ready(state.iteration)
  compile_s = time.perf_counter() - t
  box = {"s": state}

  def call():
    box["s"], metrics = trainer.run(box["s"], iterations)
    jax.block_until_ready(box["s"].iteration)
  sps = (trainer.num_seeds * trainer.num_envs * trainer.config.num_steps * iterations
         / _timed(call, repeats))
  return sps, compile_s


def main(argv: Sequence[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog="python -m pvp_jax.bench", description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--config", default="experiments/velocity.py")
  parser.add_argument("--num-envs", default="1024,4096,16384")
  parser.add_argument("--methods", default="none,pvp,simsiam,spr,vae",
                      help="SRL methods for the full-training rows ('' skips training)")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  parser.add_argument("--repeats", type=int, default=5)
  parser.add_argument("--iterations", type=int, default=2, help="train steps per timed call")
  parser.add_argument("--skip", default="", help="comma list of physics,env,rollout to skip")
  parser.add_argument("--out", default=None, help="JSON output path")
  args = parser.parse_args(argv)
  overrides = {k: sweep.parse_value(v)
               for k, v in (sweep.parse_assignment(s, "--set") for s in args.set)}
  env_counts = [int(n) for n in args.num_envs.split(",")]
  methods = [m for m in args.methods.split(",") if m]
  skip = set(filter(None, args.skip.split(",")))
  from pvp_jax.training import make_trainer  # noqa: PLC0415

  rows = []
  for num_envs in env_counts:
    base = {**overrides, "num_envs": num_envs, "num_seeds": 1}
    for i, method in enumerate(methods or ["none"]):
      config = train.load_config(args.config, {**base, "srl.method": method})
      trainer = make_trainer(config)
      state = trainer.init()
      row = {"num_envs": num_envs, "method": method, "task": config.env.name,
             "substeps": int(getattr(trainer.env, "n_substeps", 0))}
      if i == 0:
        if "physics" not in skip:
          row["physics_sps"] = physics_only(trainer.env, num_envs, args.repeats)
        if "env" not in skip:
          row["env_sps"] = env_only(trainer, state, args.repeats)
        if "rollout" not in skip:
          row["rollout_sps"] = rollout_only(trainer, state, args.repeats)
      if methods:
        row["train_sps"], row["compile_s"] = training(trainer, state, args.repeats,
                                                      args.iterations)
      row["peak_mem_gb"] = _peak_memory_gb()
      rows.append(row)
      print(json.dumps(row), flush=True)

  result = {"device": str(jax.devices()[0]), "device_kind": jax.devices()[0].device_kind,
            "jax": jax.__version__, "config": args.config, "overrides": overrides,
            "date": time.strftime("%Y-%m-%d"), "argv": sys.argv, "rows": rows}
  if args.out:
    with open(args.out, "w") as f:
      json.dump(result, f, indent=1)
  cols = ["num_envs", "method", "physics_sps", "env_sps", "rollout_sps", "train_sps",
          "compile_s", "peak_mem_gb"]
  print("| " + " | ".join(cols) + " |")
  print("|" + "---|" * len(cols))
  for row in rows:
    print("| " + " | ".join(_fmt(row.get(c)) for c in cols) + " |")
  return 0


def _fmt(v) -> str:
  if v is None:
    return ""
  if isinstance(v, float):
    return f"{v:,.0f}" if v >= 100 else f"{v:.2f}"
  return str(v)


if __name__ == "__main__":
  sys.exit(main())
