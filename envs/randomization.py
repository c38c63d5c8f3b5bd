"""Per-environment domain randomisation of the MJX model, in the form Brax's
DomainRandomizationVmapWrapper takes: `fn(sys, rng) -> (batched sys, in_axes)`; the
wrapper swaps the batched model into `env.sys` inside its vmap, so the env must read
every physical parameter from `self.sys` (envs/humanoid.py does).

Push perturbations are not model changes; they happen in the env's step."""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jp
import ml_collections
import mujoco
import numpy as np
from mujoco import mjx

from envs.checks import check, check_range

RANDOMIZED_FIELDS = ("geom_friction", "pair_friction", "body_mass", "body_inertia",
                     "body_ipos", "actuator_gainprm", "actuator_biasprm")


def default_randomization_config() -> ml_collections.ConfigDict:
  return ml_collections.ConfigDict(dict(
      enabled=True,
      floor_friction=(0.4, 1.25),     # sliding friction of the floor and its pairs
      link_mass_scale=(0.9, 1.1),     # every body but world and base (inertia scaled too)
      base_mass_offset=(-1.0, 3.0),   # kg added to the base
      base_com_offset=(-0.03, 0.03),  # m, per axis
      kp_scale=(0.9, 1.1),            # per actuator
      kd_scale=(0.9, 1.1),
      push_interval_s=(5.0, 15.0),
      push_velocity=0.5,              # m/s, max planar velocity kick (uniform per axis)
  ))


def check_randomization_config(d: ml_collections.ConfigDict, ctrl_dt: float) -> None:
  """The `domain_randomization` section; pushes come at most once per control step."""
  check_range("domain_randomization.floor_friction", d.floor_friction, lower=1e-3)
  check_range("domain_randomization.link_mass_scale", d.link_mass_scale, lower=1e-3)
  check_range("domain_randomization.base_mass_offset", d.base_mass_offset)
  check_range("domain_randomization.base_com_offset", d.base_com_offset)
  check_range("domain_randomization.kp_scale", d.kp_scale, lower=1e-3)
  check_range("domain_randomization.kd_scale", d.kd_scale, lower=0.0)
  check_range("domain_randomization.push_interval_s", d.push_interval_s, lower=ctrl_dt)
  check(d.push_velocity >= 0, "domain_randomization.push_velocity", d.push_velocity, ">= 0")


@dataclasses.dataclass(frozen=True)
class ModelIds:
  """Indices the randomisation and privileged observations need."""

  floor_geom: int
  floor_pairs: np.ndarray  # pair ids with the floor as one geom
  root_body: int


def model_ids(model: mujoco.MjModel, floor_geom: int, root_body: int) -> ModelIds:
  pairs = np.array([i for i in range(model.npair)
                    if floor_geom in (model.pair_geom1[i], model.pair_geom2[i])], dtype=np.int32)
  return ModelIds(floor_geom, pairs, root_body)


def make_randomization_fn(cfg: ml_collections.ConfigDict, ids: ModelIds
                          ) -> Callable[[mjx.Model, jax.Array], tuple[mjx.Model, mjx.Model]]:
  """Returns fn(sys, rng) with rng of shape (num_envs, 2)."""

  def one(sys: mjx.Model, key: jax.Array) -> dict[str, jax.Array]:
    k_fr, k_link, k_base, k_com, k_kp, k_kd = jax.random.split(key, 6)
    friction = jax.random.uniform(k_fr, (), minval=cfg.floor_friction[0],
                                  maxval=cfg.floor_friction[1])
    geom_friction = sys.geom_friction.at[ids.floor_geom, 0].set(friction)
    pair_friction = sys.pair_friction
    if ids.floor_pairs.size:
      pair_friction = pair_friction.at[ids.floor_pairs, 0:2].set(friction)
    nbody = sys.body_mass.shape[0]
    scale = jax.random.uniform(k_link, (nbody,), minval=cfg.link_mass_scale[0],
                               maxval=cfg.link_mass_scale[1])
    scale = scale.at[0].set(1.0).at[ids.root_body].set(1.0)
    body_mass = sys.body_mass * scale
    body_inertia = sys.body_inertia * scale[:, None]
    dmass = jax.random.uniform(k_base, (), minval=cfg.base_mass_offset[0],
                               maxval=cfg.base_mass_offset[1])
    body_mass = body_mass.at[ids.root_body].add(dmass)
    dcom = jax.random.uniform(k_com, (3,), minval=cfg.base_com_offset[0],
                              maxval=cfg.base_com_offset[1])
    body_ipos = sys.body_ipos.at[ids.root_body].add(dcom)
    nu = sys.actuator_gainprm.shape[0]
    kp = jax.random.uniform(k_kp, (nu,), minval=cfg.kp_scale[0], maxval=cfg.kp_scale[1])
    kd = jax.random.uniform(k_kd, (nu,), minval=cfg.kd_scale[0], maxval=cfg.kd_scale[1])
    # <position> actuator: force = kp*ctrl - kp*q - kv*dq (gainprm[0], biasprm[1], biasprm[2]).
    gainprm = sys.actuator_gainprm.at[:, 0].multiply(kp)
    biasprm = sys.actuator_biasprm.at[:, 1].multiply(kp).at[:, 2].multiply(kd)
    return dict(geom_friction=geom_friction, pair_friction=pair_friction,
                body_mass=body_mass, body_inertia=body_inertia, body_ipos=body_ipos,
                actuator_gainprm=gainprm, actuator_biasprm=biasprm)

  def randomize(sys: mjx.Model, rng: jax.Array) -> tuple[mjx.Model, mjx.Model]:
    rng = jp.asarray(rng)
    if rng.ndim != 2:
      raise ValueError(f"randomization_fn: rng must have shape (num_envs, 2), got {rng.shape}")
    values = jax.vmap(lambda k: one(sys, k))(rng)
    in_axes = jax.tree_util.tree_map(lambda _: None, sys)
    in_axes = in_axes.tree_replace({name: 0 for name in RANDOMIZED_FIELDS})
    return sys.tree_replace(values), in_axes

  return randomize
