"""A deployable policy in one small file: the actor's parameters plus what rebuilds it.

    save_policy("runs/x/policy.msgpack", trainer, state, seed=0)
    policy = load_policy("runs/x/policy.msgpack")
    action = policy.act(proprio)          # deterministic, jittable, raw proprio in

The file (flax msgpack) holds `Trainer.deploy_params` (actor + proprio normaliser) as
numpy arrays and metadata: the resolved training config as JSON, proprio and action
sizes, PvP's zero-slot size, env name, pvp_jax version. No env or optimiser state, so it
is KBs to a few MB. `load_policy` rebuilds the network with `make_trainer(config)` and
acts through `Trainer.policy_fn`, the function training rollouts and the tests use, so
loaded and trained policies cannot diverge; a file whose parameters do not fit that
network is refused, naming the file and the leaves that differ.
"""

from __future__ import annotations

import os
import pathlib
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from flax import serialization

import pvp_jax
from pvp_jax import config as config_lib
from pvp_jax.checkpoint import leaf_manifest, manifest_mismatch

POLICY_FILE = "policy.msgpack"
FORMAT = "pvp_jax.policy"
FORMAT_VERSION = 1
_META_KEYS = ("format", "format_version", "pvp_jax_version", "env_name", "algorithm",
              "config_json", "proprio_dim", "action_dim", "pvp_slot", "seed", "params")


def policy_file(seed: int) -> str:
  """The file name of seed `seed`'s policy in a run folder: POLICY_FILE for seed 0."""
  return POLICY_FILE if seed == 0 else POLICY_FILE.replace(".msgpack", f"_seed{seed}.msgpack")


class PolicyError(ValueError):
  """A policy file is unreadable or does not fit the network its config builds."""


class Policy(NamedTuple):
  """A loaded policy. `act(proprio [..., proprio_dim]) -> action [..., action_dim]`."""

  path: pathlib.Path
  config: ml_collections.ConfigDict
  params: Any
  act: Callable[[jax.Array], jax.Array]
  env_name: str
  proprio_dim: int
  action_dim: int
  pvp_slot: int
  metadata: dict


def param_spec(trainer) -> Any:
  """Shapes and dtypes of `trainer.deploy_params` (traced, nothing runs or compiles)."""
  return jax.eval_shape(lambda: trainer.deploy_params(trainer.init(), 0))


def write_policy(path: str | os.PathLike, trainer, deploy_params: Any,
                 seed: int = 0) -> pathlib.Path:
  """Writes `deploy_params` (a `Trainer.deploy_params` tree) with the metadata of
  `trainer`; atomic (temporary file + rename), so a killed run never leaves half a file."""
  path = pathlib.Path(path)
  payload = {
      "format": FORMAT, "format_version": FORMAT_VERSION,
      "pvp_jax_version": pvp_jax.__version__,
      "env_name": str(trainer.config.env.name), "algorithm": str(trainer.config.algorithm),
      "config_json": trainer.config.to_json_best_effort(),
      "proprio_dim": int(trainer.proprio_dim), "action_dim": int(trainer.env.action_size),
      "pvp_slot": trainer.pvp_slot_size, "seed": int(seed),
      "params": jax.tree.map(np.asarray, jax.device_get(deploy_params)),
  }
  path.parent.mkdir(parents=True, exist_ok=True)
  tmp = path.with_name(path.name + ".tmp")
  tmp.write_bytes(serialization.msgpack_serialize(payload))
  os.replace(tmp, path)
  return path


def save_policy(path: str | os.PathLike, trainer, state, seed: int = 0) -> pathlib.Path:
  """The deterministic policy of seed `seed` of a training state, as one small file; it
  records the seed's index among the point's seeds (seed_offset + seed)."""
  return write_policy(path, trainer, trainer.deploy_params(state, seed),
                      int(trainer.config.seed_offset) + seed)


def read_policy_file(path: str | os.PathLike) -> dict:
  """The raw payload (metadata + numpy params), format-checked; builds nothing."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise FileNotFoundError(f"policy file {path} does not exist (a training run writes "
                            f"<workdir>/{POLICY_FILE})")
  try:
    payload = serialization.msgpack_restore(path.read_bytes())
  except Exception as e:  # noqa: BLE001 - msgpack raises many types for broken bytes
    raise PolicyError(f"policy file {path} is unreadable (not msgpack, truncated or "
                      f"corrupted): {type(e).__name__}: {e}") from e
  if not isinstance(payload, dict) or payload.get("format") != FORMAT:
    got = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
    raise PolicyError(f"policy file {path} is not a pvp_jax policy (format {got!r}, "
                      f"expected {FORMAT!r})")
  if payload.get("format_version") != FORMAT_VERSION:
    raise PolicyError(f"policy file {path} has format_version "
                      f"{payload.get('format_version')!r}; this pvp_jax reads "
                      f"{FORMAT_VERSION}")
  missing = [k for k in _META_KEYS if k not in payload]
  if missing:
    raise PolicyError(f"policy file {path} lacks the entries {missing}")
  return payload


def stored_config(payload: dict, path: str | os.PathLike = "") -> ml_collections.ConfigDict:
  """The training config of a policy file; keys added to pvp_jax after the file was
  written take their defaults, so older files stay readable."""
  try:
    return config_lib.from_json(payload["config_json"])
  except (TypeError, ValueError) as e:
    raise PolicyError(f"policy file {path}: stored config is not valid JSON: {e}") from e


def load_policy(path: str | os.PathLike, env=None) -> Policy:
  """Reads a policy file and rebuilds its actor. `env`: an env already built (e.g. an
  evaluation env with other physics) to reuse instead of building the stored one; its
  observation and action sizes must match the file's."""
  from pvp_jax.training import make_trainer  # noqa: PLC0415 (heavy import)

  path = pathlib.Path(path)
  payload = read_policy_file(path)
  config = stored_config(payload, path)
  trainer = make_trainer(config, env=env)
  built = {"proprio_dim": int(trainer.proprio_dim), "action_dim": int(trainer.env.action_size),
           "pvp_slot": trainer.pvp_slot_size}
  differ = [f"{k}: file {payload[k]}, network {v}" for k, v in built.items()
            if int(payload[k]) != v]
  if differ:
    raise PolicyError(f"policy file {path} does not fit the network its config builds "
                      f"(env {config.env.name!r}): {'; '.join(differ)}")
  params = payload["params"]
  mismatch = manifest_mismatch(leaf_manifest(params), leaf_manifest(param_spec(trainer)),
                               "file", "network")
  if mismatch:
    raise PolicyError(f"policy file {path}: parameters do not fit the network its config "
                      f"builds: {mismatch}")
  params = jax.tree.map(jnp.asarray, params)
  metadata = {k: payload[k] for k in _META_KEYS if k not in ("params", "config_json")}
  return Policy(path=path, config=trainer.config, params=params,
                act=trainer.policy_fn(params), env_name=str(payload["env_name"]),
                proprio_dim=built["proprio_dim"], action_dim=built["action_dim"],
                pvp_slot=built["pvp_slot"], metadata=metadata)
