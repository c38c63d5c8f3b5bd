"""Checks of the task configs, kept beside the defaults they check. Each failure names the
key, the value and what is allowed, in the trainer config's words and exception
(`pvp_jax.config`, a module without JAX or MuJoCo imports)."""

from __future__ import annotations

from typing import Any

from pvp_jax.config import _fail as fail

__all__ = ["check", "check_range", "fail"]


def check(cond: bool, key: str, value: Any, allowed: str) -> None:
  if not cond:
    fail(key, value, allowed)


def check_range(key: str, value: Any, lower: float | None = None) -> None:
  """A pair (low, high) with low <= high, and low >= `lower` when given."""
  ok = (isinstance(value, (tuple, list)) and len(value) == 2
        and all(isinstance(v, (int, float)) for v in value) and value[0] <= value[1])
  if ok and lower is not None:
    ok = value[0] >= lower
  check(ok, key, value, "a pair (low, high) with low <= high"
        + (f" and low >= {lower}" if lower is not None else ""))
