"""MJX-ready robot models written by this project (LimX Oli, Unitree G1).

`robots.get(name)` gives a robot's module (its `SPEC`, `constants` and `load_model`), so
tools that take a robot by name look it up in one place."""

from __future__ import annotations

import importlib
import types

NAMES = ("oli", "g1")


def get(name: str) -> types.ModuleType:
  """The module `robots.<name>`; a name outside `NAMES` fails naming the allowed ones."""
  if name not in NAMES:
    raise ValueError(f"robot {name!r} is not known; allowed: {list(NAMES)}")
  return importlib.import_module(f"robots.{name}")
