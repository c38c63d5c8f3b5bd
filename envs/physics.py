"""Physics backend of the MJX tasks: the `physics` config section (its defaults beside
their checks), MJX-JAX or MuJoCo Warp (`physics.impl`), the solver options set on the
MuJoCo model, the model edits that are speed levers, and the contact and constraint
buffers MuJoCo Warp preallocates."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jp
import ml_collections
import mujoco
import numpy as np
from mujoco import mjx
try:
  from mujoco.mjx import warp as mjx_warp
except ImportError:  # MJX before 3.3.5 has no Warp backend
  mjx_warp = None

from envs import terrain
from envs.checks import check, fail

PHYSICS_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
                 "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
PHYSICS_JACOBIANS = {"auto": mujoco.mjtJacobian.mjJAC_AUTO,
                     "dense": mujoco.mjtJacobian.mjJAC_DENSE,
                     "sparse": mujoco.mjtJacobian.mjJAC_SPARSE}
PHYSICS_MATMUL_PRECISIONS = ("default", "high", "highest", "tensorfloat32", "float32")


# ----------------------------------------------------------------------------- config

def default_physics_config() -> dict:
  """MuJoCo solver settings applied to the robot model (the speed levers of
  docs/performance.md); None keeps the robot file's value."""
  return dict(iterations=ml_collections.config_dict.placeholder(int),
              ls_iterations=ml_collections.config_dict.placeholder(int),
              cone="pyramidal", jacobian="auto", impl="jax",
              self_collisions=True,    # False keeps only the floor <pair>s
              # matmul precision of the MJX step (a jax.default_matmul_precision
              # value, e.g. "highest": full float32 instead of TF32 on NVIDIA GPUs);
              # None keeps the process's JAX setting
              matmul_precision=ml_collections.config_dict.placeholder(str),
              # MuJoCo Warp (impl="warp") preallocates contacts (one pool shared
              # by the batch) and constraint rows per env; None: the bound the
              # model's collision pairs allow (warp_buffer_sizes)
              warp_contacts_per_env=ml_collections.config_dict.placeholder(int),
              warp_constraints_per_env=ml_collections.config_dict.placeholder(int))


def check_physics_config(ph: ml_collections.ConfigDict) -> None:
  """The `physics` section."""
  for k in ("iterations", "ls_iterations"):
    check(ph[k] is None or (isinstance(ph[k], int) and ph[k] >= 1), f"physics.{k}", ph[k],
          "None (the robot file's) or an integer >= 1")
  check(ph.cone in PHYSICS_CONES, "physics.cone", ph.cone, f"one of {list(PHYSICS_CONES)}")
  check(ph.jacobian in PHYSICS_JACOBIANS, "physics.jacobian", ph.jacobian,
        f"one of {list(PHYSICS_JACOBIANS)}")
  check(isinstance(ph.self_collisions, bool), "physics.self_collisions", ph.self_collisions,
        "True or False")
  check(ph.impl in ("auto", "jax", "warp"), "physics.impl", ph.impl,
        "'auto' (Warp on a GPU, else MJX-JAX), 'jax' or 'warp' (needs warp-lang)")
  if ph.impl == "warp" and not warp_installed():
    fail("physics.impl", ph.impl, "'jax', or 'warp' once warp-lang, a dependency of "
         "pvp_jax, loads (pip install -e .; MuJoCo Warp needs mujoco-mjx[warp])")
  for k, low in (("warp_contacts_per_env", 2), ("warp_constraints_per_env", 1)):
    check(ph[k] is None or (isinstance(ph[k], int) and ph[k] >= low), f"physics.{k}",
          ph[k], f"None (the model's bound) or an integer >= {low}")
  check(ph.matmul_precision is None or ph.matmul_precision in PHYSICS_MATMUL_PRECISIONS,
        "physics.matmul_precision", ph.matmul_precision,
        f"None (JAX's setting) or one of {list(PHYSICS_MATMUL_PRECISIONS)}")


# ---------------------------------------------------------------------------- backend

def warp_installed() -> bool:
  """Whether physics.impl='warp' can run: MJX with its Warp backend and warp-lang."""
  return mjx_warp is not None and bool(mjx_warp.WARP_INSTALLED)


def resolve_impl(name: str, backend: str, warp: bool, num_devices: int = 1) -> str:
  """physics.impl -> 'jax' or 'warp'. 'auto' is MuJoCo Warp on one GPU (several times
  MJX-JAX's training throughput there, docs/performance.md) and MJX-JAX elsewhere: on a
  CPU Warp is much slower, and over several devices Warp's contact pool
  (one array for the whole batch) does not shard (the trainer passes its device count).
  A GPU without warp-lang falls back with a notice (warp-lang is a dependency, so that
  is a broken install)."""
  if name != "auto":
    return name
  if backend != "gpu" or num_devices > 1:
    return "jax"
  if not warp:
    print("[pvp_jax] physics.impl='auto': warp-lang does not load, so MJX-JAX runs "
          "(3-4x slower on a GPU, docs/performance.md; pip install -e . installs MuJoCo "
          "Warp)")
    return "jax"
  return "warp"


def resolve_jacobian(name: str, backend: str) -> mujoco.mjtJacobian:
  """physics.jacobian -> MuJoCo's enum. 'auto' is MuJoCo's choice (dense below 60 DoF)
  except on XLA:CPU, where sparse is faster and avoids a deadlock: with dense, jaxlib 0.10's batched LAPACK Cholesky (mass matrix
  and solver Hessian factorised concurrently) blocks every CPU pool thread from 64 envs."""
  if name == "auto" and backend == "cpu":
    return mujoco.mjtJacobian.mjJAC_SPARSE
  return PHYSICS_JACOBIANS[name]


# ------------------------------------------------------------------------------ model

def remove_self_collision_pairs(scene: mujoco.MjSpec) -> None:
  """Deletes the explicit contact pairs that do not involve the floor (the robots
  collide through <pair>s only), in place: a speed lever (fewer constraint rows)."""
  floor = terrain.floor_geom_name(scene)
  for pair in list(scene.pairs):
    if floor not in (pair.geomname1, pair.geomname2):
      scene.delete(pair)


def remove_unread_sensors(scene: mujoco.MjSpec, read: Sequence[str]) -> None:
  """Deletes the sensors the task does not read, in place. MJX evaluates every sensor at
  every substep, and an accelerometer alone adds a full RNE pass (rne_postconstraint):
  Oli physics-only +15% on the CPU without it, the same trajectory."""
  for sensor in list(scene.sensors):
    if sensor.name not in read:
      scene.delete(sensor)


def apply_physics_options(mj_model: mujoco.MjModel, cfg: ml_collections.ConfigDict) -> None:
  """Timestep and solver settings of the task config, on the MuJoCo model (so the MJX
  model and a MuJoCo C reference built from it agree)."""
  ph = cfg.physics
  mj_model.opt.timestep = cfg.sim_dt
  if ph.iterations is not None:
    mj_model.opt.iterations = ph.iterations
  if ph.ls_iterations is not None:
    mj_model.opt.ls_iterations = ph.ls_iterations
  mj_model.opt.cone = PHYSICS_CONES[ph.cone]
  mj_model.opt.jacobian = resolve_jacobian(ph.jacobian, jax.default_backend())
  if not mj_model.dof_damping.any():
    # MuJoCo C skips Euler's implicit damping when no DoF is damped; MJX 3.17 does not
    # (one more mass-matrix factorisation and solve per substep, same result up to
    # rounding), so it is switched off here: Oli physics-only +3-5% on the CPU.
    mj_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP


def put_model(mj_model: mujoco.MjModel, impl: str) -> mjx.Model:
  """The MJX model on the resolved backend ('jax' or 'warp'), on this process's first
  device: MJX's default, `jax.devices()[0]`, belongs to process 0 in a run of several
  processes, and the others cannot address it."""
  sys = mjx.put_model(mj_model, device=jax.local_devices()[0], impl=impl)
  if impl == "warp":
    # MuJoCo Warp printf's from the GPU, per env and substep, whenever a solver cap
    # or a buffer is hit; the fast physics hits its caps by design, and buffer
    # overflows are reported as physics/buffer_overflow instead
    sys = sys.tree_replace({"opt._impl.warn_overflow": 0})
  return sys


# ---------------------------------------------------------------------- Warp buffers

_G = mujoco.mjtGeom
# The most contacts MuJoCo's collision function returns for a pair of these geom types;
# any other pair (a heightfield, meshes) may return up to mjMAXCONPAIR.
_PAIR_CONTACTS = {
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_SPHERE}): 1,
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_CAPSULE}): 2,
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_BOX}): 4,
    frozenset({_G.mjGEOM_SPHERE}): 1,
    frozenset({_G.mjGEOM_SPHERE, _G.mjGEOM_CAPSULE}): 1,
    frozenset({_G.mjGEOM_CAPSULE}): 2,
}


def warp_buffer_sizes(m: mujoco.MjModel, cfg: ml_collections.ConfigDict) -> tuple[int, int]:
  """(contacts, constraint rows) per env that MuJoCo Warp preallocates: the config's
  values, else the bound of the model's explicit <pair>s (the robot files collide only
  through them), limited joints, friction-loss DoFs and equalities. Overflowing either
  drops physics silently, so the env reports `physics/buffer_overflow`."""
  ph = cfg.physics
  if np.any(m.geom_contype | m.geom_conaffinity) and ph.warp_contacts_per_env is None:
    raise ValueError("physics.warp_contacts_per_env=None: the model also collides through "
                     "contype/conaffinity, which has no bound here; set it explicitly")
  # At least 2 per env: Brax's AutoResetWrapper leaves a leaf alone whose leading
  # dimension differs from the batch's, which is what keeps the pool out of its resets.
  contacts = ph.warp_contacts_per_env or max(2, sum(
      _PAIR_CONTACTS.get(frozenset({m.geom_type[m.pair_geom1[p]], m.geom_type[m.pair_geom2[p]]}),
                         mujoco.mjMAXCONPAIR) for p in range(m.npair)))
  dims = [int(d) for d in m.pair_dim] or [3]
  rows_per_contact = max(2 * (d - 1) if ph.cone == "pyramidal" and d > 1 else d for d in dims)
  other_rows = int(m.jnt_limited.sum()) + int((m.dof_frictionloss > 0).sum()) + 6 * m.neq
  rows = ph.warp_constraints_per_env or contacts * rows_per_contact + other_rows
  return int(contacts), int(rows)


def put_data(m: mujoco.MjModel, d: mujoco.MjData, cfg: ml_collections.ConfigDict,
             num_envs: int) -> mjx.Data:
  """MuJoCo C data `d` as the MJX data of one env of a batch of `num_envs`: MuJoCo Warp
  sizes its buffers for the batch, and they must hold the contacts and constraint rows
  of `d` (the stand pose)."""
  if cfg.physics.impl == "jax":
    return mjx.put_data(m, d, device=jax.local_devices()[0], impl="jax")
  contacts, rows = warp_buffer_sizes(m, cfg)
  check(contacts >= d.ncon, "physics.warp_contacts_per_env", contacts,
        f">= {d.ncon} (the stand pose's contacts)")
  check(rows >= d.nefc, "physics.warp_constraints_per_env", rows,
        f">= {d.nefc} (the stand pose's constraint rows)")
  return mjx.put_data(m, d, device=jax.local_devices()[0], impl="warp",
                      naconmax=contacts * num_envs, njmax=rows)


def buffer_overflow(data: mjx.Data) -> jax.Array:
  """1.0 when MuJoCo Warp dropped contacts or constraint rows since the episode began
  (its overflow bits); the solver's iteration caps are reached by design, and a bad
  qacc is a non-finite state."""
  flags = mjx_warp.mjwp_types.OverflowType
  buffers = flags.ALL & ~(flags.ITERATIONS | flags.LS_ITERATIONS | flags.BADQACC)
  overflow = data._impl.overflow & int(buffers)  # noqa: SLF001
  return jp.any(overflow != 0).astype(jp.float32)
