"""Task registry: `envs.make(name, **overrides)`.

Each task registers a factory and a function returning its default ConfigDict;
overrides are validated against those defaults before the environment is built.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import ml_collections

from pvp_jax.config import ConfigError


class UnknownTaskError(ConfigError, KeyError):
  """A task name that is not registered: a ConfigError (the CLIs print it as one line)
  and, for callers that look a name up, a KeyError."""
  __str__ = BaseException.__str__   # KeyError's would quote the message


@dataclasses.dataclass(frozen=True)
class TaskSpec:
  env_class: Callable[..., Any]
  default_config: Callable[[], ml_collections.ConfigDict]


_TASKS: dict[str, TaskSpec] = {}


def register(name: str, env_class: Callable[..., Any],
             default_config: Callable[[], ml_collections.ConfigDict]) -> None:
  _TASKS[name] = TaskSpec(env_class, default_config)


def _load_tasks() -> None:
  """Imports the task modules (they register themselves) on first use, so that light
  parts of envs (envs.motions, envs.layout) load without JAX."""
  import envs.tasks  # noqa: F401,PLC0415


def registered() -> tuple[str, ...]:
  _load_tasks()
  return tuple(sorted(_TASKS))


def default_config(name: str) -> ml_collections.ConfigDict:
  return _spec(name).default_config()


def _spec(name: str) -> TaskSpec:
  _load_tasks()
  if name not in _TASKS:
    raise UnknownTaskError(f"config key 'env.name' got {name!r}; allowed: one of "
                           f"{list(registered())} (the registered tasks)")
  return _TASKS[name]


def make(name: str, config: ml_collections.ConfigDict | None = None, **overrides: Any):
  """Builds task `name` from its defaults, `config` (a full or partial ConfigDict) and
  keyword overrides (dotted keys allowed via nested dicts: `reward={'scales': {...}}`)."""
  spec = _spec(name)
  cfg = spec.default_config()
  if config is not None:
    apply_overrides(cfg, config.to_dict() if hasattr(config, "to_dict") else dict(config),
                    where=name)
  apply_overrides(cfg, overrides, where=name)
  return spec.env_class(config=cfg)


def apply_overrides(cfg: ml_collections.ConfigDict, overrides: dict[str, Any],
                    where: str = "config", prefix: str = "") -> None:
  """Updates `cfg` in place; an unknown key fails with its full dotted name."""
  for key, value in overrides.items():
    full = f"{prefix}{key}"
    if key not in cfg:
      raise KeyError(f"{where}: unknown config key {full!r}; allowed keys here: "
                     f"{sorted(cfg.keys())}")
    if isinstance(cfg[key], ml_collections.ConfigDict) and isinstance(value, dict):
      apply_overrides(cfg[key], value, where, prefix=f"{full}.")
    elif isinstance(cfg[key], ml_collections.ConfigDict) and isinstance(
        value, ml_collections.ConfigDict):
      apply_overrides(cfg[key], value.to_dict(), where, prefix=f"{full}.")
    else:
      try:
        cfg[key] = value
      except TypeError as e:
        raise TypeError(f"{where}: config key {full!r} got {value!r} "
                        f"({type(value).__name__}); expected {type(cfg[key]).__name__}") from e
