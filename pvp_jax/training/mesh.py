"""Data parallelism: the env axis is sharded over a 1-D device mesh ('data') by jax.jit
shardings; parameters are replicated and XLA all-reduces the gradients (GSPMD), so 1 and
D devices compute the same numbers."""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from pvp_jax.training.state import TrainState

AXIS = "data"


def make_mesh(devices) -> Mesh:
  return Mesh(np.array(devices), (AXIS,))


def replicated(mesh: Mesh) -> NamedSharding:
  return NamedSharding(mesh, P())


def state_shardings(mesh: Mesh, state: TrainState) -> TrainState:
  """Learner replicated, env batch sharded over the mesh."""
  replicated = NamedSharding(mesh, P())
  env_sharded = NamedSharding(mesh, P(AXIS))
  return TrainState(
      learner=jax.tree.map(lambda _: replicated, state.learner),
      env_state=jax.tree.map(lambda _: env_sharded, state.env_state),
      iteration=replicated)


def constrain_envs(mesh: Mesh, tree, axis: int):
  """Shard axis `axis` (the per-seed env axis) of every leaf over the mesh."""
  def constrain(x):
    spec = [None] * x.ndim
    spec[axis] = AXIS
    return jax.lax.with_sharding_constraint(x, NamedSharding(mesh, P(*spec)))
  return jax.tree.map(constrain, tree)
