"""Any ONNX policy in our envs: one float32 input, the observation [batch, N], and one
float32 output, the action [batch, A], of any names, the batch dimension fixed or free
(ours from `pvp_jax.export`, or one trained and exported in another framework).

    policy = load_onnx_policy("policy.onnx", obs_dim=515, action_dim=31,
                              expects="env 'LimX-Oli-31dof-Velocity' ...")
    actions = policy(obs)           # numpy, any leading shape
    act = policy.jax_act            # jittable: onnxruntime through jax.pure_callback

onnxruntime runs it on the host. An evaluation rollout calls it once per control step
for the whole batch of envs (the MuJoCo C reference reaches the host the same way), so
an ONNX graph of any operators runs, not only those a converter back to JAX would know.
"""

from __future__ import annotations

import os
import pathlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pvp_jax.policy import PolicyError


class OnnxPolicy(NamedTuple):
  """A loaded ONNX policy; `batch` is the model's fixed batch size (None: free)."""

  path: pathlib.Path
  session: object            # onnxruntime.InferenceSession
  input_name: str
  output_name: str
  obs_dim: int
  action_dim: int
  batch: int | None

  def __call__(self, obs: np.ndarray) -> np.ndarray:
    """Actions [..., A] float32 of observations [..., N]."""
    obs = np.asarray(obs, np.float32)
    flat = obs.reshape(-1, self.obs_dim)
    if self.batch is None:
      actions = self._run(flat)
    else:   # a fixed batch: zero-padded chunks of it
      rows = flat.shape[0]
      padded = np.zeros((-(-rows // self.batch) * self.batch, self.obs_dim), np.float32)
      padded[:rows] = flat
      actions = np.concatenate([self._run(padded[i:i + self.batch])
                                for i in range(0, len(padded), self.batch)])[:rows]
    return actions.reshape(obs.shape[:-1] + (self.action_dim,))

  def _run(self, obs: np.ndarray) -> np.ndarray:
    (out,) = self.session.run([self.output_name], {self.input_name: obs})
    return np.asarray(out, np.float32)

  @property
  def jax_act(self):
    """obs [..., N] -> actions [..., A], jittable (one host call per evaluation)."""
    def act(obs: jax.Array) -> jax.Array:
      shape = jax.ShapeDtypeStruct(obs.shape[:-1] + (self.action_dim,), jnp.float32)
      return jax.pure_callback(self, shape, obs.astype(jnp.float32),
                               vmap_method="broadcast_all")
    return act


def _first_line(error: BaseException) -> str:
  text = str(error).strip()
  return text.splitlines()[0] if text else type(error).__name__


def _dims(value_info) -> list[int | None]:
  """The shape of an input or output; None for a named (free) or unknown dimension."""
  return [d if isinstance(d, int) else None for d in (value_info.shape or [])]


def load_onnx_policy(path: str | os.PathLike, obs_dim: int, action_dim: int,
                     expects: str = "") -> OnnxPolicy:
  """Opens `path` with onnxruntime and checks it against the env: one float32 input
  [batch, obs_dim], one float32 output [batch, action_dim]. A file that does not fit is
  refused in one line naming the file, what it has and what the env expects (`expects`:
  a description of the env's observation, see deploy.describe_observation)."""
  import onnxruntime  # noqa: PLC0415 (optional at import time of pvp_jax)

  path = pathlib.Path(path)
  need = (f"one float32 input [batch, {obs_dim}] (the observation) and one float32 output "
          f"[batch, {action_dim}] (the action)")
  where = f"; {expects}" if expects else ""
  if not path.is_file():
    raise PolicyError(f"ONNX policy {path}: no such file")
  options = onnxruntime.SessionOptions()
  options.log_severity_level = 3   # errors only: a refusal below says what is wrong
  try:
    session = onnxruntime.InferenceSession(str(path), options,
                                           providers=["CPUExecutionProvider"])
  except Exception as e:  # noqa: BLE001 - onnxruntime raises its own types for bad files
    raise PolicyError(f"ONNX policy {path} is unreadable (not ONNX, truncated or invalid): "
                      f"{_first_line(e)}") from e
  inputs, outputs = session.get_inputs(), session.get_outputs()
  if len(inputs) != 1 or len(outputs) != 1:
    names = lambda xs: ", ".join(f"{x.name!r} {_dims(x)}" for x in xs) or "none"  # noqa: E731
    raise PolicyError(f"ONNX policy {path} has {len(inputs)} inputs ({names(inputs)}) and "
                      f"{len(outputs)} outputs ({names(outputs)}); allowed: {need}{where}")
  x, y = inputs[0], outputs[0]
  for kind, info in (("input", x), ("output", y)):
    if info.type != "tensor(float)":
      raise PolicyError(f"ONNX policy {path}: {kind} {info.name!r} is {info.type}; allowed: "
                        f"{need}{where}")
  dims = _dims(x)
  if len(dims) != 2 or dims[1] != obs_dim:
    size = dims[1] if len(dims) == 2 else None
    got = (f"takes {size} values per observation" if size is not None
           else f"has the shape {[d if d is not None else 'batch' for d in dims]}")
    raise PolicyError(f"ONNX policy {path}: input {x.name!r} {got}; the env expects "
                      f"{obs_dim}{where}")
  batch = dims[0] if dims[0] is not None and dims[0] >= 1 else None
  probe = np.zeros((batch or 1, obs_dim), np.float32)
  try:
    (out,) = session.run([y.name], {x.name: probe})
  except Exception as e:  # noqa: BLE001
    raise PolicyError(f"ONNX policy {path} fails on a zero observation [{batch or 1}, "
                      f"{obs_dim}]: {_first_line(e)}") from e
  if np.shape(out) != (batch or 1, action_dim):
    raise PolicyError(f"ONNX policy {path}: output {y.name!r} has the shape {list(np.shape(out))} "
                      f"for a batch of {batch or 1}; the env has {action_dim} actions, "
                      f"expected [{batch or 1}, {action_dim}]")
  return OnnxPolicy(path=path, session=session, input_name=x.name, output_name=y.name,
                    obs_dim=obs_dim, action_dim=action_dim, batch=batch)
