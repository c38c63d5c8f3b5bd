"""Peer benchmark: MuJoCo Playground's G1 joystick task trained by Brax PPO.

    pip install -e ".[peer]"
    python benchmarks/peer_playground.py --num-envs 8192 [--impl warp|jax] [--steps 5000000]
        [--offline] [--out peer.json]

Why: pvp_jax's throughput claims are relative to the reference stack of the field, run on
the same GPU. This script runs that stack as its authors configure it (Playground's
`G1JoystickFlatTerrain` with `locomotion_params.brax_ppo_config`, its domain randomisation,
Brax's PPO) and reports two numbers that `python -m pvp_jax.bench` also reports for ours:

- physics_env_steps_per_s: the jitted, vmapped env step alone (zero actions), after two
  warm-up calls (the state after a step differs in structure from the state after a
  reset, so the second call compiles again);
- train_env_steps_per_s: Brax's own `training/sps` (evaluation time excluded), the median
  of the epochs after the first two (the first holds the training compile, the second
  was still warming up in our runs).

`--offline` strips the G1 visual meshes instead of fetching MuJoCo Menagerie, which the
task loads them from: they have contype 0 and conaffinity 0 and explicit inertials sit
on every body, so neither contacts nor dynamics change. `--smoke` runs a seconds-long CPU
check of the script itself, not a measurement.
"""

import argparse
import functools
import json
import re
import statistics
import time

import jax
import jax.numpy as jnp

ENV_NAME = "G1JoystickFlatTerrain"


def _patch_brax_for_current_jax():
  """Brax 0.14's PPO still calls `jax.device_put_replicated` / `_sharded`, which current
  JAX removed; on one host they stack per-device copies, which `pmap` then places."""
  if not hasattr(jax, "device_put_replicated"):
    jax.device_put_replicated = lambda x, devices: jax.tree.map(
        lambda a: jnp.stack([a] * len(devices)), x)
  if not hasattr(jax, "device_put_sharded"):
    jax.device_put_sharded = lambda shards, devices: jax.tree.map(
        lambda *xs: jnp.stack(xs), *shards)


def _use_meshless_g1_assets():
  """Point Playground's G1 at its own XML with the visual mesh geoms removed."""
  from mujoco_playground._src.locomotion.g1 import base, g1_constants
  xmls = g1_constants.ROOT_PATH / "xmls"

  def assets():
    robot = (xmls / "g1_mjx_feetonly.xml").read_text()
    robot = re.sub(r"\s*<mesh [^>]*?/>", "", robot, flags=re.S)
    robot = re.sub(r'\s*<geom [^>]*?mesh="[^"]*"[^>]*?/>', "", robot, flags=re.S)
    files = {"g1_mjx_feetonly.xml": robot.encode(), "sensor.xml": (xmls / "sensor.xml").read_bytes()}
    files.update({f.name: f.read_bytes() for f in (xmls / "assets").glob("*")})
    return files

  base.get_assets = assets


def physics_rate(env, num_envs: int, steps: int) -> tuple[float, float]:
  """(env steps/s of the vmapped env step, its compile seconds)."""
  reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
  state = reset(jax.random.split(jax.random.PRNGKey(0), num_envs))
  action = jnp.zeros((num_envs, env.action_size))
  start = time.perf_counter()
  for _ in range(2):
    state = step(state, action)
  jax.block_until_ready(state.reward)
  compile_s = time.perf_counter() - start
  start = time.perf_counter()
  for _ in range(steps):
    state = step(state, action)
  jax.block_until_ready(state.reward)
  return steps * num_envs / (time.perf_counter() - start), compile_s


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("--num-envs", type=int, default=8192, help="Playground's default: 8192")
  parser.add_argument("--impl", choices=("jax", "warp"), default="warp",
                      help="Playground's physics backend: MuJoCo Warp (its default) or MJX-JAX")
  parser.add_argument("--steps", type=int, default=5_000_000,
                      help="training env steps, split into --epochs epochs")
  parser.add_argument("--epochs", type=int, default=6, help="training epochs (>= 3)")
  parser.add_argument("--physics-steps", type=int, default=50, help="timed env steps of the physics row")
  parser.add_argument("--offline", action="store_true", help="strip visual meshes, no Menagerie")
  parser.add_argument("--smoke", action="store_true", help="seconds-long CPU check, not a measurement")
  parser.add_argument("--out", help="write the results as JSON here")
  args = parser.parse_args(argv)
  for name in ("num_envs", "steps", "physics_steps"):
    if getattr(args, name) < 1:
      parser.error(f"--{name.replace('_', '-')} got {getattr(args, name)}; allowed: an integer >= 1")
  if args.epochs < 3:
    parser.error(f"--epochs got {args.epochs}; allowed: an integer >= 3 (the first two are warm-up)")

  try:
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from mujoco_playground import wrapper
    from mujoco_playground._src.locomotion.g1 import joystick, randomize
    from mujoco_playground.config import locomotion_params
  except ImportError as error:
    raise SystemExit(f"peer_playground: {error}; install the peer with pip install -e \".[peer]\"")
  _patch_brax_for_current_jax()
  if args.offline:
    _use_meshless_g1_assets()

  config = joystick.default_config()
  config.impl = args.impl
  env = joystick.Joystick(task="flat_terrain", config=config)
  num_envs = 8 if args.smoke else args.num_envs
  result = {"peer": f"mujoco_playground {ENV_NAME} + brax PPO", "impl": args.impl,
            "devices": [str(d) for d in jax.devices()], "num_envs": num_envs,
            "ctrl_dt": float(config.ctrl_dt), "sim_dt": float(config.sim_dt)}
  rate, compile_s = physics_rate(env, num_envs, 2 if args.smoke else args.physics_steps)
  result.update(physics_env_steps_per_s=rate, physics_compile_s=compile_s)
  print(f"physics: {rate:,.0f} env steps/s at {num_envs} envs", flush=True)

  params = dict(locomotion_params.brax_ppo_config(ENV_NAME))
  network = params.pop("network_factory")
  params.update(num_envs=num_envs, num_timesteps=args.steps, num_evals=args.epochs + 1,
                run_evals=False)
  if args.smoke:
    params.update(num_timesteps=4 * 8 * 4 * 3, batch_size=8, num_minibatches=2, unroll_length=4,
                  num_eval_envs=2, episode_length=20)
  epochs = []

  def progress(step, metrics):
    if "training/sps" in metrics:
      epochs.append({"step": int(step), "sps": float(metrics["training/sps"])})
      print(f"epoch at {int(step):,} env steps: {epochs[-1]['sps']:,.0f} env steps/s", flush=True)

  start = time.perf_counter()
  ppo.train(environment=env, **params, seed=1, progress_fn=progress,
            network_factory=functools.partial(ppo_networks.make_ppo_networks, **network),
            wrap_env_fn=wrapper.wrap_for_brax_training,
            randomization_fn=randomize.domain_randomize)
  timed = [e["sps"] for e in epochs[2:]] or [e["sps"] for e in epochs]
  result.update(train_wall_s=time.perf_counter() - start, train_epochs=epochs,
                train_env_steps_per_s=statistics.median(timed) if timed else None,
                unroll_length=params["unroll_length"], batch_size=params["batch_size"],
                num_minibatches=params["num_minibatches"])
  print(json.dumps(result, indent=1))
  if args.out:
    with open(args.out, "w") as f:
      json.dump(result, f, indent=1)


if __name__ == "__main__":
  main()
