"""Multi-process training through JAX's distributed runtime: one process per host, each
with its local devices; the trainer's mesh spans the devices of all of them (jax.devices()),
each process steps the envs of its devices and XLA's collectives reduce the gradients.

`initialize(config.distributed)` runs before anything else touches JAX. Process 0 alone
writes the logs and the policy file; every process takes part in the orbax checkpoints.
A collective that fails because another process died ends the run with `PeerFailure`
(the CLI prints it as one line) instead of waiting for it.
"""

from __future__ import annotations

import contextlib
import os
import re

import jax
import ml_collections
import numpy as np

from pvp_jax.config import ConfigError


class PeerFailure(RuntimeError):
  """A collective with the other processes of a multi-process run failed."""


def scheduler_process_count() -> int | None:
  """The number of processes of this job as the scheduler environment that
  jax.distributed.initialize auto-detects reports it (SLURM, Open MPI, Kubernetes, Cloud
  TPU), or None outside one. JAX's own detection, so both agree on what they see."""
  from jax._src import clusters  # noqa: PLC0415 (JAX's cluster registry, no public API)
  for env in clusters.ClusterEnv._cluster_types:  # noqa: SLF001
    if not env.opt_in_only_method and env.is_env_present():
      return int(env.get_process_count())
  return None


def wanted(d: ml_collections.ConfigDict) -> bool:
  """Whether `d` (config.distributed) asks for several processes: a coordinator or a
  process count > 1 set, or, all unset, a scheduler that runs more than one process
  (one scheduled process trains alone, on all its devices)."""
  if d.coordinator or d.num_processes > 1:
    return True
  if d.num_processes == 1:
    return False
  return (scheduler_process_count() or 1) > 1


def initialize(d: ml_collections.ConfigDict) -> bool:
  """jax.distributed.initialize with `d`'s settings (unset ones from the scheduler's
  environment) when `wanted(d)`; CPU collectives over gloo, so CPU processes can train
  together too. Returns whether this is a multi-process run. A setting the scheduler
  does not supply either fails as a ConfigError naming the key."""
  if not wanted(d):
    return False
  if jax.distributed.is_initialized():
    return jax.process_count() > 1
  jax.config.update("jax_cpu_collectives_implementation", "gloo")
  try:
    jax.distributed.initialize(
        coordinator_address=d.coordinator or None,
        num_processes=None if d.num_processes == -1 else int(d.num_processes),
        process_id=None if d.process_id == -1 else int(d.process_id),
        initialization_timeout=int(d.initialization_timeout),
        heartbeat_timeout_seconds=int(d.heartbeat_timeout))
  except ValueError as e:   # a parameter neither given nor found in the environment
    raise ConfigError(f"config keys 'distributed.*' got coordinator={d.coordinator!r}, "
                      f"num_processes={d.num_processes}, process_id={d.process_id}; "
                      "allowed: all three set, or unset under a scheduler that jax."
                      f"distributed.initialize reads (SLURM, Open MPI): {e}") from e
  except Exception as e:  # noqa: BLE001 - the runtime raises XlaRuntimeError and others
    raise PeerFailure(f"process {d.process_id} of {d.num_processes} could not join the "
                      f"coordinator {d.coordinator or '(from the scheduler)'} within "
                      f"distributed.initialization_timeout={d.initialization_timeout} s: "
                      f"{type(e).__name__}: {first_line(e)}") from e
  # The first collective connects the processes' CPU collectives (gloo), and it waits
  # 30 s for its peers only: now all of them are here, while building the env and
  # compiling may later hold one back for longer.
  barrier("pvp_jax: processes joined")
  return jax.process_count() > 1


def is_primary() -> bool:
  """Process 0: the one that writes logs, config, the policy file and DONE."""
  return jax.process_index() == 0


def any_process(flag: bool) -> bool:
  """True on every process when `flag` is True on any (a stop request that only some
  processes received, e.g. a SIGTERM to one host)."""
  if jax.process_count() == 1:
    return flag
  from jax.experimental import multihost_utils  # noqa: PLC0415
  return bool(np.any(multihost_utils.process_allgather(np.int32(flag))))


def barrier(name: str) -> None:
  """Waits for every process to reach `name` (e.g. DONE written before any reads it)."""
  if jax.process_count() > 1:
    from jax.experimental import multihost_utils  # noqa: PLC0415
    multihost_utils.sync_global_devices(name)


def first_line(error: BaseException) -> str:
  lines = [line.strip() for line in str(error).splitlines() if line.strip()]
  return lines[0] if lines else type(error).__name__


def peer_failure(error: BaseException) -> PeerFailure:
  """`error` (a failed computation of a multi-process run) as a PeerFailure."""
  return PeerFailure(f"process {jax.process_index()} of {jax.process_count()}: a computation "
                     "with the other processes failed; another process probably stopped "
                     f"(see its log): {type(error).__name__}: {first_line(error)}")


@contextlib.contextmanager
def failures_as_peer_failure():
  """In a run of several processes, a failed computation (a collective whose peer is
  gone) becomes a PeerFailure; in a run of one, errors pass unchanged."""
  try:
    yield
  except (jax.errors.JaxRuntimeError, ValueError) as error:
    if jax.process_count() > 1 and is_runtime_status(error):
      raise peer_failure(error) from error
    raise


def is_runtime_status(error: BaseException) -> bool:
  """An error of XLA's runtime (its message starts with a status code such as
  'UNKNOWN:' or 'UNAVAILABLE:'; some collectives raise it as a ValueError)."""
  if isinstance(error, jax.errors.JaxRuntimeError):
    return True
  return re.match(r"[A-Z_]+: ", first_line(error)) is not None


def exit_now(status: int) -> None:
  """Ends this process at once: after a peer failure the distributed runtime's shutdown
  would wait distributed.heartbeat_timeout for the dead process and then abort."""
  os._exit(status)
