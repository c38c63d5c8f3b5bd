"""`make_trainer`: a validated config -> the env, the networks, the SRL method, the
device mesh and the Trainer."""

from __future__ import annotations

import jax
import ml_collections
import numpy as np

from pvp_jax import tsd
from pvp_jax.config import validate, with_method_defaults
from pvp_jax.networks import make_actor_critic
from pvp_jax.srl import make_method
from pvp_jax.srl.pvp import privileged_indices
from pvp_jax.training import mesh as mesh_lib
from pvp_jax.training.env_wrappers import physics_impl, wrap_env
from pvp_jax.training.trainer import Trainer


def make_trainer(config: ml_collections.ConfigDict, env=None) -> Trainer:
  """Validates `config`, builds the env (from config.env when `env` is None), the
  networks, the SRL method and the device mesh."""
  import envs as env_registry  # noqa: PLC0415 (keeps pvp_jax importable without envs)
  from envs import physics  # noqa: PLC0415

  config = validate(with_method_defaults(config))
  devices = jax.local_devices()
  num_devices = len(devices) if config.num_devices == -1 else int(config.num_devices)
  if env is None:
    overrides = config.env.overrides
    overrides = overrides.to_dict() if hasattr(overrides, "to_dict") else dict(overrides)
    if overrides.get("physics", {}).get("impl") == "auto":   # it depends on num_devices too
      impl = physics.resolve_impl("auto", jax.default_backend(), physics.warp_installed(),
                                  num_devices)
      overrides["physics"] = {**overrides["physics"], "impl": impl}
    env = env_registry.make(config.env.name, **overrides)
  episode_length = int(config.env.episode_length)
  if episode_length == -1:
    episode_length = getattr(env, "episode_length", None)
    if not isinstance(episode_length, int) or episode_length < 1:
      raise ValueError("config key 'env.episode_length' is -1 but the env has no integer "
                       "`episode_length` attribute; set env.episode_length >= 1")
  sizes = env.observation_size
  if not isinstance(sizes, dict) or set(sizes) < {"state", "privileged_state"}:
    raise ValueError(f"env {config.env.name!r}: observation_size must be a dict with "
                     f"'state' and 'privileged_state'; got {sizes!r}")
  proprio_dim = int(np.prod(sizes["state"]))
  privileged_dim = int(np.prod(sizes["privileged_state"]))

  if num_devices > len(devices):
    raise ValueError(f"config key 'num_devices' got {num_devices}; allowed: -1 or 1.."
                     f"{len(devices)} (local devices)")
  if config.num_envs % num_devices:
    raise ValueError(f"config key 'num_envs' got {config.num_envs}; allowed: a multiple of "
                     f"the number of devices ({num_devices})")
  if num_devices > 1 and physics_impl(env) == "warp":
    raise ValueError(f"config key 'num_devices' got {num_devices}; allowed with the env's "
                     "physics.impl='warp': 1 (MuJoCo Warp's contact pool is one array for "
                     "the whole batch, which is not sharded)")
  mesh = mesh_lib.make_mesh(devices[:num_devices])

  method = (make_method(config.srl, int(config.network.matmul_align),
                        str(config.network.compute_dtype))
            if config.algorithm == "ppo" else None)
  pvp_indices = None
  if method is not None and method.name == "pvp":
    pvp_indices = privileged_indices(env.obs_layout["privileged_state"],
                                     tuple(config.srl.pvp.privileged_terms))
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
                                      int(config.seed)),
                 net=net, method=method, mesh=mesh, proprio_dim=proprio_dim,
                 privileged_dim=privileged_dim, pvp_indices=pvp_indices,
                 student_net=student_net)
