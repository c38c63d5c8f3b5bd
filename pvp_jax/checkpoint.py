"""Resumable checkpoints of the full training state with orbax.

The state pytree is saved with a JSON manifest of its leaves (path, shape, dtype), so a
checkpoint from another configuration is refused with a message naming the first leaves
that differ instead of failing deep inside orbax, and an unreadable checkpoint is
reported as such. Saving never deletes a good checkpoint before the new one is complete
(orbax writes to a temporary folder and renames it). A save returns once the state's
arrays are copied to host memory, so training goes on (and may donate those arrays) while
a background thread writes the files. In a run of several processes every
process saves and restores its own shards (orbax's multi-host checkpointing; the folder
must be one they share), and a checkpoint resumes with the process count that wrote it.
"""

from __future__ import annotations

import os
import pathlib
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

CHECKPOINT_DIR = "checkpoints"


class CheckpointError(RuntimeError):
  """A checkpoint is missing, unreadable or does not fit the current configuration."""


def leaf_manifest(tree: Any) -> list[list[Any]]:
  """[path, shape, dtype] of every leaf, in tree order."""
  leaves = jax.tree_util.tree_leaves_with_path(tree)
  return [[jax.tree_util.keystr(path), list(np.shape(leaf)), str(jax.numpy.dtype(
      leaf.dtype if hasattr(leaf, "dtype") else np.asarray(leaf).dtype))]
          for path, leaf in leaves]  # from the metadata: a leaf may span other processes


def manifest_mismatch(saved: list, expected: list, saved_name: str = "checkpoint",
                      expected_name: str = "current config") -> str | None:
  """First differences between two `leaf_manifest`s, as one line (None if equal)."""
  saved_map = {p: (tuple(s), d) for p, s, d in saved}
  expected_map = {p: (tuple(s), d) for p, s, d in expected}
  problems = [f"{p}: missing in {saved_name}" for p in expected_map.keys() - saved_map.keys()]
  problems += [f"{p}: in {saved_name} but not in {expected_name}"
               for p in saved_map.keys() - expected_map.keys()]
  problems += [f"{p}: {saved_name} has shape {list(saved_map[p][0])} {saved_map[p][1]}, "
               f"{expected_name} needs {list(expected_map[p][0])} {expected_map[p][1]}"
               for p in expected_map.keys() & saved_map.keys() if saved_map[p] != expected_map[p]]
  if not problems:
    return None
  problems.sort()
  more = f" (and {len(problems) - 5} more)" if len(problems) > 5 else ""
  return "; ".join(problems[:5]) + more


def _payload(tree: Any) -> dict[str, Any]:
  """Non-empty leaves by position (orbax refuses zero-size arrays, e.g. MJX's `act` of
  a model without actuator state); empty ones are rebuilt from the template."""
  return {f"{i:05d}": leaf for i, leaf in enumerate(jax.tree_util.tree_leaves(tree))
          if np.size(leaf) > 0}


class Checkpointer:
  """Keeps the last `max_to_keep` checkpoints of a run under `workdir/checkpoints`."""

  def __init__(self, workdir: str | os.PathLike, max_to_keep: int = 3):
    if max_to_keep < 1:
      raise ValueError(f"checkpoint.max_to_keep={max_to_keep}; must be >= 1")
    self.directory = pathlib.Path(workdir).resolve() / CHECKPOINT_DIR
    self._manager = ocp.CheckpointManager(
        self.directory,
        options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True,
                                             enable_async_checkpointing=True))

  def latest_step(self) -> int | None:
    self.wait()   # every read sees the saves before it
    return self._manager.latest_step()

  def save(self, step: int, state: Any, metadata: dict[str, Any] | None = None) -> None:
    """Starts writing the checkpoint of `step`: returns when `state` is on the host, before
    the files are written. The next `save`, `wait` or `close` waits for the write and
    raises its error, if any."""
    meta = {"manifest": leaf_manifest(state), "num_processes": jax.process_count(),
            **(metadata or {})}
    self._manager.save(step, args=ocp.args.Composite(
        state=ocp.args.StandardSave(_payload(state)), meta=ocp.args.JsonSave(meta)), force=True)

  def wait(self) -> None:
    """Waits until the checkpoint being written is complete on disk."""
    self._manager.wait_until_finished()

  def metadata(self, step: int | None = None) -> tuple[int, dict[str, Any]]:
    """(step, the metadata saved with it) for `step` (default: latest), without the state."""
    self.wait()   # every read sees the saves before it
    step = self._manager.latest_step() if step is None else step
    if step is None:
      raise CheckpointError(f"no checkpoint found in {self.directory}")
    if step not in self._manager.all_steps():
      raise CheckpointError(f"no checkpoint for step {step} in {self.directory}; "
                            f"available: {sorted(self._manager.all_steps())}")
    try:
      return step, self._manager.restore(step, args=ocp.args.Composite(
          meta=ocp.args.JsonRestore()))["meta"]
    except Exception as e:  # noqa: BLE001 - orbax raises many types for broken files
      raise CheckpointError(f"checkpoint {self.directory / str(step)} is unreadable "
                            f"(truncated or corrupted): {type(e).__name__}: {e}") from e

  def restore(self, like: Any, step: int | None = None) -> tuple[Any, dict[str, Any]]:
    """Restores the state at `step` (default: latest) into the structure of `like`."""
    step, meta = self.metadata(step)
    processes = int(meta.get("num_processes", 1))
    if processes != jax.process_count():
      raise CheckpointError(
          f"checkpoint {self.directory / str(step)} was written by a run of {processes} "
          f"process(es), this run has {jax.process_count()}; allowed: resume with "
          f"distributed.num_processes={processes} (the same processes and devices)")
    mismatch = manifest_mismatch(meta.get("manifest", []), leaf_manifest(like))
    if mismatch:
      raise CheckpointError(f"checkpoint {self.directory / str(step)} does not fit the "
                            f"current configuration: {mismatch}")
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _payload(like))
    try:
      payload = self._manager.restore(step, args=ocp.args.Composite(
          state=ocp.args.StandardRestore(abstract)))["state"]
    except Exception as e:  # noqa: BLE001
      raise CheckpointError(f"checkpoint {self.directory / str(step)} is unreadable "
                            f"(truncated or corrupted): {type(e).__name__}: {e}") from e
    leaves, treedef = jax.tree_util.tree_flatten(like)
    leaves = [payload.get(f"{i:05d}", leaf) for i, leaf in enumerate(leaves)]
    return jax.tree_util.tree_unflatten(treedef, leaves), meta

  def close(self) -> None:
    self._manager.close()
