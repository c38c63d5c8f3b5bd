"""`make_trainer`: a validated config -> the env, the networks, the SRL method, the
device mesh and the Trainer."""

from __future__ import annotations

import jax
import ml_collections
import numpy as np

from pvp_jax import tsd
from pvp_jax.config import ConfigError, validate, with_method_defaults
from pvp_jax.networks import make_actor_critic
from pvp_jax.srl import make_method
from pvp_jax.srl.pvp import privileged_indices
from pvp_jax.training import mesh as mesh_lib
from pvp_jax.training.env_wrappers import physics_impl, wrap_env
from pvp_jax.training.trainer import Trainer


def make_trainer(config: ml_collections.ConfigDict, env=None) -> Trainer:
  """Validates `config`, builds the env (from config.env when `env` is None), the
  networks, the SRL method and the device mesh."""
  config = validate(with_method_defaults(config))
  devices = jax.devices()   # of every process in a multi-process run
  num_devices = _num_devices(config, len(devices))
  if env is None:
    env = _make_env(config, num_devices)
  episode_length = int(config.env.episode_length)
  if episode_length == -1:
    episode_length = getattr(env, "episode_length", None)
    if not isinstance(episode_length, int) or episode_length < 1:
      raise ConfigError(f"config key 'env.episode_length' got -1 but env {config.env.name!r} "
                        "has no integer episode_length of its own; allowed: an integer >= 1")
  sizes = env.observation_size
  if not isinstance(sizes, dict) or set(sizes) < {"state", "privileged_state"}:
    raise ValueError(f"env {config.env.name!r}: observation_size must be a dict with "
                     f"'state' and 'privileged_state'; got {sizes!r}")
  proprio_dim = int(np.prod(sizes["state"]))
  privileged_dim = int(np.prod(sizes["privileged_state"]))

  if config.num_envs % num_devices:
    raise ConfigError(f"config key 'num_envs' got {config.num_envs}; allowed: a multiple of "
                      f"the number of devices ({num_devices})")
  if num_devices > 1 and physics_impl(env) == "warp":
    raise ConfigError(f"config key 'num_devices' got {config.num_devices} ({num_devices} "
                      "devices); allowed with the env's physics.impl='warp': 1 (MuJoCo "
                      "Warp's contact pool is one array for the whole batch, which is not "
                      "sharded); physics.impl='auto' or 'jax' runs MJX-JAX over several")
  mesh = mesh_lib.make_mesh(devices[:num_devices])
  shuffle_blocks = _shuffle_blocks(config, num_devices)

  method = (make_method(config.srl, int(config.network.matmul_align),
                        str(config.network.compute_dtype))
            if config.algorithm == "ppo" else None)
  pvp_indices = None
  if method is not None and method.name == "pvp":
    try:
      pvp_indices = privileged_indices(env.obs_layout["privileged_state"],
                                       tuple(config.srl.pvp.privileged_terms))
    except ValueError as e:
      raise ConfigError(str(e)) from e
  slot = len(pvp_indices) if (pvp_indices is not None
                              and config.srl.target_encoder == "policy") else 0
  if config.algorithm == "tsd":
    actor_dim = privileged_dim
  else:
    actor_dim = proprio_dim + slot
  critic_dim = proprio_dim if config.symmetric_critic else privileged_dim
  net = make_actor_critic(config.network, actor_dim, critic_dim, int(env.action_size))
  student_net = tsd.student_network(net, proprio_dim) if config.algorithm == "tsd" else None

  return Trainer(config=config, env=env,
                 wrapped_env=wrap_env(env, episode_length,
                                      int(config.num_seeds) * int(config.num_envs),
                                      int(config.seed),
                                      int(config.seed_offset) * int(config.num_envs)),
                 net=net, method=method, mesh=mesh, proprio_dim=proprio_dim,
                 privileged_dim=privileged_dim, pvp_indices=pvp_indices,
                 student_net=student_net, shuffle_blocks=shuffle_blocks)


def _num_devices(config: ml_collections.ConfigDict, available: int) -> int:
  """The mesh size: num_devices -1 takes every device (of every process). A run of
  several processes spans all their devices, since each process steps its own envs."""
  if config.num_devices == -1:
    return available
  num_devices = int(config.num_devices)
  if jax.process_count() > 1 and num_devices != available:
    raise ConfigError(f"config key 'num_devices' got {num_devices}; allowed in a run of "
                      f"{jax.process_count()} processes: -1 or {available} (all their "
                      "devices)")
  if num_devices > available:
    raise ConfigError(f"config key 'num_devices' got {num_devices}; allowed: -1 or 1.."
                      f"{available} (the devices here)")
  return num_devices


def resolved_physics_impl(config: ml_collections.ConfigDict,
                          num_devices: int | None = None) -> str | None:
  """config's env.overrides.physics.impl as it runs here: 'auto' resolved for the mesh of
  `num_devices` (default: config.num_devices of this machine's devices), MJX-JAX over
  several devices, where MuJoCo Warp cannot run. None for an env without the setting."""
  from envs import physics  # noqa: PLC0415 (keeps pvp_jax importable without envs)

  impl = config.env.overrides.get("physics", {}).get("impl")
  if impl != "auto":
    return impl
  if num_devices is None:
    num_devices = _num_devices(config, len(jax.devices()))
  return physics.resolve_impl("auto", jax.default_backend(), physics.warp_installed(),
                              num_devices)


def _make_env(config: ml_collections.ConfigDict, num_devices: int):
  """The task config.env names, with physics.impl 'auto' resolved for this mesh (said in
  one line where that is MJX-JAX on GPUs)."""
  import envs as env_registry  # noqa: PLC0415 (keeps pvp_jax importable without envs)

  overrides = config.env.overrides
  overrides = overrides.to_dict() if hasattr(overrides, "to_dict") else dict(overrides)
  if overrides.get("physics", {}).get("impl") == "auto":   # it depends on num_devices too
    if num_devices > 1 and jax.default_backend() == "gpu" and jax.process_index() == 0:
      print(f"[pvp_jax] physics.impl='auto': MJX-JAX over {num_devices} devices (MuJoCo "
            "Warp runs on one device only)", flush=True)
    overrides["physics"] = {**overrides["physics"],
                            "impl": resolved_physics_impl(config, num_devices)}
  return env_registry.make(config.env.name, **overrides)


def _shuffle_blocks(config: ml_collections.ConfigDict, num_devices: int) -> int:
  """1 for ppo.shuffle 'global'; the device count for 'device', whose minibatches take
  equal shares from every device."""
  if config.ppo.shuffle == "global" or num_devices == 1:
    return 1
  batch = int(config.num_envs) * int(config.num_steps)
  keys = ["ppo.num_minibatches"] + (["tsd.num_minibatches"] if config.algorithm == "tsd" else [])
  for key in keys:
    minibatches = int(config[key.split(".")[0]].num_minibatches)
    if (batch // minibatches) % num_devices:
      raise ConfigError(f"config key {key!r} got {minibatches}; allowed with ppo.shuffle="
                        f"'device' on {num_devices} devices: a divisor of num_envs * "
                        f"num_steps = {batch} whose minibatches ({batch // minibatches} "
                        f"samples) split evenly over the devices")
  return num_devices
