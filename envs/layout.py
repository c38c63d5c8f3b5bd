"""Named, ordered slices of a flat observation vector.

SRL methods select observation terms by name (PvP takes `base_lin_vel` out of the
privileged state), so every environment publishes the layout of its observations.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable, Sequence

import numpy as np


@dataclasses.dataclass(frozen=True)
class ObsLayout:
  """Ordered (term name, size) pairs of one flat observation vector."""

  terms: tuple[tuple[str, int], ...]

  @classmethod
  def of(cls, terms: Iterable[tuple[str, int]]) -> "ObsLayout":
    terms = tuple((str(n), int(s)) for n, s in terms)
    names = [n for n, _ in terms]
    if len(set(names)) != len(names):
      raise ValueError(f"ObsLayout: duplicate term names in {names}")
    for name, size in terms:
      if size <= 0:
        raise ValueError(f"ObsLayout: term {name!r} has size {size}; sizes must be > 0")
    return cls(terms)

  @property
  def names(self) -> tuple[str, ...]:
    return tuple(n for n, _ in self.terms)

  @property
  def size(self) -> int:
    return sum(s for _, s in self.terms)

  def slice(self, name: str) -> slice:
    start = 0
    for term, size in self.terms:
      if term == name:
        return slice(start, start + size)
      start += size
    raise KeyError(f"observation term {name!r} not in layout; available: {list(self.names)}")

  def indices(self, names: Sequence[str]) -> np.ndarray:
    """Flat indices of the given terms, in the order given."""
    return np.concatenate([np.arange(self.size)[self.slice(n)] for n in names]).astype(np.int32)
