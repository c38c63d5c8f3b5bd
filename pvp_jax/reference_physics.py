"""The MuJoCo C reference physics of the evaluator: a humanoid task whose control steps
MuJoCo C runs at 1 kHz with MuJoCo's default solver iterations, on the task's nominal
model, while every other part of the env (observations, rewards, commands, resets) is
the task's own code.

Why: a physics speed lever (dt 0.005 instead of 0.002, fewer solver iterations, feet-only
contacts, ...) is only kept if the same trained policy behaves the same in a slower, more
exact simulator. `ReferencePhysicsEnv` replaces the env's `simulate` (the physics of one
control step) and nothing else, so both sides start from the same states and draw the
same commands.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os

import jax
import ml_collections
import mujoco
import numpy as np
from mujoco import mjx
from mujoco import rollout as mj_rollout

from envs.humanoid import HumanoidEnv
from envs.velocity import VelocityEnv
from pvp_jax.config import ConfigError



@dataclasses.dataclass(frozen=True)
class ReferencePhysics:
  """Settings of the MuJoCo C reference (MuJoCo's default solver iterations)."""

  dt: float = 0.001
  iterations: int = 100
  ls_iterations: int = 50


def reference_model(mj_model: mujoco.MjModel, physics: ReferencePhysics) -> mujoco.MjModel:
  """A copy of the (nominal) env's MjModel at the reference dt and solver iterations."""
  model = copy.deepcopy(mj_model)
  model.opt.timestep = physics.dt
  model.opt.iterations = physics.iterations
  model.opt.ls_iterations = physics.ls_iterations
  return model


def _state_slices(model: mujoco.MjModel, spec: int) -> dict[int, slice]:
  """Where each component of a `spec` state vector lies (components in bit order)."""
  out, offset = {}, 0
  for i in range(mujoco.mjtState.mjNSTATE.value):
    bit = 1 << i
    if spec & bit:
      size = mujoco.mj_stateSize(model, bit)
      out[bit] = slice(offset, offset + size)
      offset += size
  return out


class ReferenceStepper:
  """Host side of the reference: `nstep` MuJoCo C steps with ctrl held, for a batch.

  A function of its inputs only: the MjData are scratch space (`mujoco.rollout` sets the
  full physics state and the warmstart of every rollout)."""

  def __init__(self, model: mujoco.MjModel, nstep: int, nthread: int | None = None):
    self.model, self.nstep = model, int(nstep)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    self.nthread = max(1, nthread or cores or 1)
    self._datas = [mujoco.MjData(model) for _ in range(self.nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    self._template = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, mujoco.MjData(model), self._template, spec)
    self._slices = _state_slices(model, spec)

  def __call__(self, qpos, qvel, act, time_, ctrl, warmstart):
    """Arrays with any leading batch shape; returns (qpos, qvel, act, time) float32 of
    the same shapes. A rollout MuJoCo stopped on a warning (divergence: it resets the
    data) comes back as NaN, so the env counts and resets it as non-finite."""
    m, S = self.model, mujoco.mjtState
    shapes = [np.shape(x) for x in (qpos, qvel, act, time_)]
    batch = int(np.prod(shapes[3]))  # time: one per env
    flat = lambda x, n: np.asarray(x, np.float64).reshape(batch, n)  # noqa: E731
    qpos, qvel, act = flat(qpos, m.nq), flat(qvel, m.nv), flat(act, m.na)
    t0 = np.asarray(time_, np.float64).reshape(batch)
    state = np.tile(self._template, (batch, 1))
    state[:, self._slices[S.mjSTATE_TIME.value]] = t0[:, None]
    state[:, self._slices[S.mjSTATE_QPOS.value]] = qpos
    state[:, self._slices[S.mjSTATE_QVEL.value]] = qvel
    state[:, self._slices[S.mjSTATE_ACT.value]] = act
    control = flat(ctrl, m.nu)[:, None, :]
    nthread = min(self.nthread, batch)
    out, _ = mj_rollout.rollout(m, self._datas[:nthread], state, control, nstep=self.nstep,
                                initial_warmstart=flat(warmstart, m.nv),
                                persistent_pool=nthread > 1)
    final = out[:, -1]
    t1 = final[:, self._slices[S.mjSTATE_TIME.value]][:, 0]
    stopped = np.abs(t1 - (t0 + self.nstep * m.opt.timestep)) > 0.5 * m.opt.timestep
    final = np.where(stopped[:, None], np.nan, final)
    parts = [final[:, self._slices[b.value]] for b in
             (S.mjSTATE_QPOS, S.mjSTATE_QVEL, S.mjSTATE_ACT)] + [t1]
    return tuple(p.astype(np.float32).reshape(s) for p, s in zip(parts, shapes))


class ReferencePhysicsEnv:
  """A humanoid task (a HumanoidEnv subclass comes after it in the bases; see
  `reference_env_class`) with the physics of each control step run by MuJoCo C.

  `simulate` sends (qpos, qvel, act, time, ctrl, warmstart) of the whole batch to
  `ReferenceStepper` through one `jax.pure_callback` (vmap_method 'broadcast_all'), sets
  the result on the mjx.Data and calls `mjx.forward`, so every derived quantity the
  observation and rewards read (xpos, xmat, site_xmat, sensordata, actuator_force) is
  consistent with it; the next reference step warm-starts from that forward's qacc.
  Known difference to the MJX env: after mjx.step the derived quantities are those of
  the start of the last substep, after forward those of the end (one substep: 1 ms at
  1 kHz, negligible). Domain randomisation must be off: the C model is the nominal one.
  """

  def __init__(self, config: ml_collections.ConfigDict,
               reference: ReferencePhysics = ReferencePhysics(), nthread: int | None = None):
    dr = config.domain_randomization.enabled
    if dr:
      raise ConfigError("reference physics: env key domain_randomization.enabled got True; "
                        "allowed: False (the MuJoCo C reference runs the nominal model; "
                        "--keep-randomization works with --physics mjx only)")
    check_reference(reference, float(config.ctrl_dt))
    super().__init__(config)
    self.reference_physics = reference
    self.stepper = ReferenceStepper(reference_model(self.mj_model, reference),
                                     reference_steps(reference, float(config.ctrl_dt)),
                                     nthread)

  def simulate(self, data: mjx.Data) -> mjx.Data:
    args = [x[None] for x in (data.qpos, data.qvel, data.act, data.time, data.ctrl,
                              data.qacc_warmstart)]
    shapes = tuple(jax.ShapeDtypeStruct(x.shape, x.dtype) for x in args[:4])
    qpos, qvel, act, time_ = jax.pure_callback(self.stepper, shapes, *args,
                                               vmap_method="broadcast_all")
    data = data.replace(qpos=qpos[0], qvel=qvel[0], act=act[0], time=time_[0])
    data = mjx.forward(self.sys, data)
    return data.replace(qacc_warmstart=data.qacc)


@functools.lru_cache(maxsize=None)
def reference_env_class(task_class: type) -> type:
  """`task_class` (a HumanoidEnv task) with the MuJoCo C reference physics."""
  if not issubclass(task_class, HumanoidEnv):
    raise ConfigError(f"reference physics: {task_class.__name__} is not a humanoid task "
                      "(envs/humanoid.py); allowed for it: --physics mjx")
  return type(f"Reference{task_class.__name__}", (ReferencePhysicsEnv, task_class),
              {"__module__": __name__})


ReferenceVelocityEnv = reference_env_class(VelocityEnv)


def nominal_physics(eval_cfg: ml_collections.ConfigDict,
                    task_defaults: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
  """The evaluation task config with the task's default `physics` section: the reference
  keeps the nominal contact pairs and cone, so a structural lever (feet-only contacts,
  elliptic cone) on the MJX side is checked against the nominal model, not copied into
  it. sim_dt stays (the reference sets its own timestep and iterations)."""
  cfg = ml_collections.ConfigDict(eval_cfg.to_dict())
  cfg.physics = ml_collections.ConfigDict(task_defaults.physics.to_dict())
  return cfg


def reference_steps(reference: ReferencePhysics, ctrl_dt: float) -> int:
  return int(round(ctrl_dt / reference.dt))


def check_reference(reference: ReferencePhysics, ctrl_dt: float) -> None:
  """Names the flag, the value and what is allowed."""
  if not (isinstance(reference.dt, (int, float)) and reference.dt > 0):
    raise ConfigError(f"--reference-dt got {reference.dt!r}; allowed: a number > 0")
  ratio = ctrl_dt / reference.dt
  if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
    raise ConfigError(f"--reference-dt got {reference.dt!r}; allowed: ctrl_dt={ctrl_dt} "
                      f"divided by a positive integer (e.g. {ctrl_dt / 10:g}, {ctrl_dt / 5:g})")
  for flag, value in (("--reference-iterations", reference.iterations),
                      ("--reference-ls-iterations", reference.ls_iterations)):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
      raise ConfigError(f"{flag} got {value!r}; allowed: an integer >= 1")

