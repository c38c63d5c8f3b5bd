"""PointMass-Velocity: a cheap pure-JAX stand-in for humanoid velocity tracking.

A 2-D point mass of unknown mass (per env) is pushed by a force a * force_scale and
damped; it must track a commanded planar velocity that is resampled every
`resample_steps`. The policy sees a history of positions, commands and actions (no
velocity: like base_lin_vel on a humanoid it has to be inferred); the critic's
privileged state carries the true velocity as term 'base_lin_vel' and the mass. The
episode ends when the mass leaves the square |x|, |y| <= bound. Follows the pvp_jax
env contract (Brax State, dict observations, ObsLayouts, per-step metrics, NaN reset).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import ml_collections
from brax.envs.base import Env, State

from envs.layout import ObsLayout
from envs.registry import register


def default_config() -> ml_collections.ConfigDict:
  c = ml_collections.ConfigDict()
  c.dt = 0.05
  c.episode_length = 100          # steps; the trainer's EpisodeWrapper time-out
  c.history = 5                   # frames of proprio history
  c.force_scale = 2.0
  c.damping = 1.0
  c.mass_range = (0.7, 1.3)
  c.command_range = 1.0           # commands ~ U(-r, r)^2 m/s
  c.resample_steps = 50
  c.bound = 8.0
  c.position_noise = 0.0          # std of the observed position
  c.reward = ml_collections.ConfigDict()
  c.reward.tracking_sigma = 0.25
  c.reward.scales = ml_collections.ConfigDict({"tracking": 1.0, "action": -0.01})
  return c


def _check(cfg: ml_collections.ConfigDict) -> None:
  def fail(key, allowed):
    raise ValueError(f"PointMass-Velocity: config key {key!r} got {cfg[key]!r}; "
                     f"allowed: {allowed}")
  for key in ("dt", "force_scale", "bound", "command_range"):
    if not cfg[key] > 0:
      fail(key, "a number > 0")
  for key in ("episode_length", "history", "resample_steps"):
    if not (isinstance(cfg[key], int) and cfg[key] >= 1):
      fail(key, "an integer >= 1")
  low, high = cfg.mass_range
  if not 0 < low <= high:
    fail("mass_range", "(low, high) with 0 < low <= high")
  if cfg.damping < 0 or cfg.position_noise < 0:
    fail("damping" if cfg.damping < 0 else "position_noise", "a number >= 0")
  if not cfg.reward.tracking_sigma > 0:
    raise ValueError(f"PointMass-Velocity: config key 'reward.tracking_sigma' got "
                     f"{cfg.reward.tracking_sigma}; allowed: a number > 0")


class PointMassVelocity(Env):
  """See module docstring. One env, unbatched; the trainer vmaps it."""

  def __init__(self, config: ml_collections.ConfigDict | None = None):
    self.config = config if config is not None else default_config()
    _check(self.config)
    self.episode_length = int(self.config.episode_length)
    h = int(self.config.history)
    self._layouts = {
        "state": ObsLayout.of([("position", 2 * h), ("velocity_commands", 2 * h),
                               ("actions", 2 * h)]),
        "privileged_state": ObsLayout.of([("base_lin_vel", 2), ("position", 2),
                                          ("velocity_commands", 2), ("actions", 2),
                                          ("mass", 1)]),
    }

  # --- contract properties ---
  @property
  def observation_size(self):
    return {k: (v.size,) for k, v in self._layouts.items()}

  @property
  def action_size(self) -> int:
    return 2

  @property
  def obs_layout(self):
    return dict(self._layouts)

  @property
  def randomization_fn(self):
    return None

  @property
  def backend(self) -> str:
    return "jax"

  # --- dynamics ---
  def _sample_command(self, rng):
    r = self.config.command_range
    return jax.random.uniform(rng, (2,), minval=-r, maxval=r)

  def _initial(self, rng):
    k_pos, k_vel, k_mass, k_cmd = jax.random.split(rng, 4)
    h = self.config.history
    pos = jax.random.uniform(k_pos, (2,), minval=-1.0, maxval=1.0)
    low, high = self.config.mass_range
    command = self._sample_command(k_cmd)
    return {
        "pos": pos,
        "vel": jax.random.uniform(k_vel, (2,), minval=-0.5, maxval=0.5),
        "mass": jax.random.uniform(k_mass, (), minval=low, maxval=high),
        "command": command,
        "timer": jnp.zeros((), jnp.int32),
        "hist_pos": jnp.tile(pos, (h, 1)),
        "hist_cmd": jnp.tile(command, (h, 1)),
        "hist_act": jnp.zeros((h, 2)),
    }

  def _obs(self, p, rng):
    noise = self.config.position_noise * jax.random.normal(rng, p["hist_pos"].shape)
    proprio = jnp.concatenate([(p["hist_pos"] + noise).reshape(-1), p["hist_cmd"].reshape(-1),
                               p["hist_act"].reshape(-1)])
    privileged = jnp.concatenate([p["vel"], p["pos"], p["command"], p["hist_act"][-1],
                                  p["mass"][None]])
    return {"state": proprio, "privileged_state": privileged}

  def _metrics(self, tracking, action_cost, vel_error, nan_reset):
    return {"reward/tracking": tracking, "reward/action": action_cost,
            "kpi/vel_error": vel_error, "nan_reset": nan_reset}

  def reset(self, rng: jax.Array) -> State:
    rng, k_init, k_obs = jax.random.split(rng, 3)
    p = self._initial(k_init)
    zero = jnp.zeros(())
    return State(pipeline_state=p, obs=self._obs(p, k_obs), reward=zero, done=zero,
                 metrics=self._metrics(zero, zero, zero, zero), info={"rng": rng})

  def step(self, state: State, action: jax.Array) -> State:
    cfg = self.config
    p = state.pipeline_state
    rng, k_cmd, k_obs, k_reset = jax.random.split(state.info["rng"], 4)
    action = jnp.clip(jnp.where(jnp.isfinite(action), action, 0.0), -1.0, 1.0)
    # Resample at the first step of every episode too: Brax's auto-reset restores the
    # same first state, so this keeps commands varied across episodes.
    resample = p["timer"] % cfg.resample_steps == 0
    command = jnp.where(resample, self._sample_command(k_cmd), p["command"])
    accel = cfg.force_scale * action / p["mass"] - cfg.damping * p["vel"]
    vel = p["vel"] + cfg.dt * accel
    pos = p["pos"] + cfg.dt * vel
    shift = lambda hist, new: jnp.concatenate([hist[1:], new[None]])  # noqa: E731
    new = {"pos": pos, "vel": vel, "mass": p["mass"], "command": command,
           "timer": p["timer"] + 1, "hist_pos": shift(p["hist_pos"], pos),
           "hist_cmd": shift(p["hist_cmd"], command), "hist_act": shift(p["hist_act"], action)}
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in jax.tree.leaves(new)]))
    new = jax.tree.map(lambda n, r: jnp.where(finite, n, r), new, self._initial(k_reset))
    vel_error = jnp.sum((new["vel"] - new["command"]) ** 2)
    tracking = jnp.exp(-vel_error / cfg.reward.tracking_sigma) * cfg.reward.scales.tracking
    action_cost = cfg.reward.scales.action * jnp.sum(action ** 2)
    done = jnp.any(jnp.abs(new["pos"]) > cfg.bound).astype(jnp.float32)
    nan_reset = 1.0 - finite.astype(jnp.float32)
    return state.replace(
        pipeline_state=new, obs=self._obs(new, k_obs), reward=tracking + action_cost,
        done=jnp.maximum(done, nan_reset),
        metrics=self._metrics(tracking, action_cost, jnp.sqrt(vel_error), nan_reset),
        info={**state.info, "rng": rng})


register("PointMass-Velocity", PointMassVelocity, default_config)
