"""The fused PPO + SRL training core: one jitted program per chunk of iterations.

  trainer = make_trainer(config, env=None)       # env built from config.env when None
  state = trainer.init(rng=None)                  # rng None: PRNGKey(config.seed)
  state, metrics = trainer.run(state, n)          # n iterations in one jitted lax.scan
  act = trainer.policy_fn(trainer.deploy_params(state, seed=0))
  action = act(proprio_obs)                       # deterministic, raw proprio in

`metrics` is a dict of arrays [num_seeds, n] (see `Trainer.run`). One iteration
(`train_step`) = rollout (lax.scan over num_steps of the vmapped env) -> reward
normalisation -> time-out bootstrap -> GAE -> epochs x minibatches of PPO (+SRL)
updates. All seeds run in one program: the learner state carries a leading seed axis
and is vmapped; the env batch is flat [num_seeds * num_envs] (so a domain-randomised
env gives every seed its own slice of models). Data parallel: the env axis is sharded
over a 1-D device mesh ('data') by jax.jit shardings; parameters are replicated and
XLA all-reduces the gradients (GSPMD), so 1 and D devices compute the same numbers.

SRL gate: the SRL term is on in iterations with iteration % srl.interval == 0. With
interval > 1 the step holds two update branches under lax.cond on the (seed-shared)
iteration: the off branch never touches the SRL parameters, their optimiser state or
EMA targets (and skips the SRL compute).

Data proportion p: the SRL loss of a minibatch sees its first `Trainer.srl_rows` samples,
about p * B (a multiple of 128 rows where B allows, at least one). The minibatch is a
slice of a fresh permutation, so they are a uniform random subset of it, as with the
paper's random masking, and the SRL compute scales with p (a Bernoulli mask over the
whole minibatch would cost what p = 1 costs).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Callable

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import optax
from brax.envs.base import State as EnvState
from brax.envs.base import Wrapper
from brax.envs.wrappers import training as brax_training
from brax.training.acme import running_statistics
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from pvp_jax import ppo, tsd
from pvp_jax.config import validate, with_method_defaults
from pvp_jax.gae import bootstrap_timeouts, compute_gae
from pvp_jax.networks import ActorCritic, make_actor_critic
from pvp_jax.srl import SlotView, SRLDims, SRLMethod, SRLState, make_method
from pvp_jax.srl.pvp import privileged_indices
from pvp_jax.srl.spr import window_valid

SRL_ROW_ALIGN = 128   # the SRL rows of a minibatch are a multiple of it (Trainer.srl_rows)


# --------------------------------------------------------------------------- state


@struct.dataclass
class LearnerState:
  """Everything one seed's learner needs to resume exactly (leading seed axis in
  TrainState). Optional parts are None when their feature is off."""
  params: Any                 # actor-critic params (the tsd teacher in algorithm 'tsd')
  opt_state: Any
  lr: jax.Array               # adaptive learning rate (shared by PPO and SRL Adams)
  rng: jax.Array
  obs_norm: Any = None        # brax running_statistics over {'state', 'privileged_state'}
  reward_norm: Any = None     # ppo.RewardNormState
  srl: Any = None             # SRLState (params + BatchNorm stats / EMA targets)
  srl_opt_state: Any = None
  student: Any = None         # tsd student actor params
  student_opt_state: Any = None


@struct.dataclass
class TrainState:
  learner: LearnerState       # leaves [num_seeds, ...]
  env_state: EnvState         # leaves [num_seeds * num_envs, ...]
  iteration: jax.Array        # int32 scalar shared by the seeds


class FinalObsWrapper(Wrapper):
  """Keeps the observation of the step before Brax's AutoResetWrapper replaces it with
  the reset observation, as info['final_obs']: V(s_T) of a time-out needs it."""

  def reset(self, rng):
    state = self.env.reset(rng)
    state.info["final_obs"] = state.obs
    return state

  def step(self, state, action):
    state = self.env.step(state, action)
    state.info["final_obs"] = state.obs
    return state


def physics_impl(env) -> str | None:
  """The MJX backend `env` runs, 'jax' or 'warp' (what its physics.impl 'auto' resolved
  to on this machine); None for an env without MJX physics settings."""
  return getattr(getattr(getattr(env, "config", None), "physics", None), "impl", None)


def wrap_env(env, episode_length: int, num_envs_total: int, seed: int = 0):
  """env -> (DomainRandomization)Vmap -> Episode(time-out) -> FinalObs -> AutoReset.
  With domain randomisation every one of the num_seeds * num_envs envs gets its own
  model (so seeds see different slices)."""
  if hasattr(env, "for_batch"):
    env = env.for_batch(num_envs_total)
  randomization_fn = getattr(env, "randomization_fn", None)
  if randomization_fn is None:
    wrapped = brax_training.VmapWrapper(env)
  else:
    rng = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), 1), num_envs_total)
    wrapped = brax_training.DomainRandomizationVmapWrapper(
        env, lambda sys: randomization_fn(sys, rng))
  wrapped = brax_training.EpisodeWrapper(wrapped, episode_length, action_repeat=1)
  return brax_training.AutoResetWrapper(FinalObsWrapper(wrapped))


# --------------------------------------------------------------------------- trainer


@dataclasses.dataclass
class Trainer:
  """Built by `make_trainer`; see the module docstring for the API."""

  config: ml_collections.ConfigDict
  env: Any
  wrapped_env: Any
  net: ActorCritic
  method: SRLMethod | None
  mesh: Mesh
  proprio_dim: int
  privileged_dim: int
  pvp_indices: np.ndarray | None
  student_net: ActorCritic | None
  _run_cache: dict = dataclasses.field(default_factory=dict)

  # ---- sizes and flags
  @property
  def num_seeds(self) -> int:
    return int(self.config.num_seeds)

  @property
  def num_envs(self) -> int:
    return int(self.config.num_envs)

  @property
  def is_tsd(self) -> bool:
    return self.config.algorithm == "tsd"

  @property
  def pvp_policy_slot(self) -> bool:
    """The actor input carries PvP's zero slot (PvP on the policy encoder)."""
    return self.method is not None and self.method.name == "pvp" and (
        self.config.srl.target_encoder == "policy")

  @property
  def pvp_slot_size(self) -> int:
    """Zeros appended to the proprio input of the actor (PvP on the policy encoder)."""
    return len(self.pvp_indices) if self.pvp_policy_slot else 0

  @property
  def pvp_columns(self) -> tuple[int, ...]:
    """The columns of the SRL target encoder's input that hold PvP's privileged part:
    the actor input's trailing slot, or pvp_indices of the privileged state."""
    if self.pvp_policy_slot:
      return tuple(range(self.proprio_dim, self.proprio_dim + len(self.pvp_indices)))
    return tuple(int(i) for i in self.pvp_indices)

  @functools.cached_property
  def optimizer(self) -> optax.GradientTransformation:
    """The actor-critic's Adam (global-norm clipped); built once, every minibatch update
    sets its learning rate in the state (ppo.with_lr)."""
    return ppo.make_optimizer(float(self.config.ppo.learning_rate),
                              float(self.config.ppo.max_grad_norm))

  @functools.cached_property
  def srl_optimizer(self) -> optax.GradientTransformation:
    """The SRL heads' Adam: PPO's learning rate, no clipping."""
    return ppo.make_optimizer(float(self.config.ppo.learning_rate), None)

  @functools.cached_property
  def student_optimizer(self) -> optax.GradientTransformation:
    """The tsd student's Adam."""
    return ppo.make_optimizer(float(self.config.tsd.student_lr),
                              float(self.config.tsd.max_grad_norm))

  @property
  def encoder_key(self) -> str:
    return "policy_encoder" if self.config.srl.target_encoder == "policy" else "value_encoder"

  # ---- observations
  def normalize(self, obs_norm, obs):
    if obs_norm is None:
      return obs
    return running_statistics.normalize(obs, obs_norm)

  def actor_input(self, nobs) -> jax.Array:
    if self.is_tsd:
      return nobs["privileged_state"]  # the teacher
    proprio = nobs["state"]
    if self.pvp_policy_slot:
      zeros = jnp.zeros(proprio.shape[:-1] + (len(self.pvp_indices),), proprio.dtype)
      return jnp.concatenate([proprio, zeros], axis=-1)
    return proprio

  def critic_input(self, nobs) -> jax.Array:
    return nobs["state"] if self.config.symmetric_critic else nobs["privileged_state"]

  # ---- init
  def init(self, rng: jax.Array | None = None) -> TrainState:
    """Fresh state for all seeds; seed i's networks and envs come from split(rng)[i]."""
    if rng is None:
      rng = jax.random.PRNGKey(int(self.config.seed))
    seed_keys = jax.random.split(rng, self.num_seeds)
    learner = jax.jit(jax.vmap(self._init_learner))(seed_keys)
    state = TrainState(learner=learner, env_state=self._reset_envs(seed_keys),
                       iteration=jnp.zeros((), jnp.int32))
    return jax.device_put(state, self._state_shardings(state))

  def _reset_envs(self, seed_keys: jax.Array) -> EnvState:
    env_keys = jax.vmap(lambda k: jax.random.split(jax.random.fold_in(k, 7), self.num_envs))(
        seed_keys).reshape(self.num_seeds * self.num_envs, -1)
    return jax.jit(self.wrapped_env.reset)(env_keys)

  def _init_learner(self, rng) -> LearnerState:
    k_net, k_srl, k_student, k_rng = jax.random.split(rng, 4)
    params = self.net.init(k_net)
    lr = jnp.asarray(self.config.ppo.learning_rate, jnp.float32)
    fields = dict(params=params, opt_state=self.optimizer.init(params), lr=lr, rng=k_rng)
    if self.config.normalize_observations:
      spec = {"state": jnp.zeros((self.proprio_dim,)),
              "privileged_state": jnp.zeros((self.privileged_dim,))}
      fields["obs_norm"] = running_statistics.init_state(spec)
    if self.config.ppo.normalize_rewards:
      fields["reward_norm"] = ppo.reward_norm_init(self.num_envs)
    if self.method is not None:
      srl_state = self.method.init(k_srl, self._srl_dims(), params[self.encoder_key])
      fields["srl"] = srl_state
      fields["srl_opt_state"] = self.srl_optimizer.init(srl_state.params)
    if self.is_tsd:
      student = tsd.init_student(self.student_net, k_student)
      fields["student"] = student
      fields["student_opt_state"] = self.student_optimizer.init(student)
    return LearnerState(**fields)

  def _srl_dims(self) -> SRLDims:
    if self.encoder_key == "policy_encoder":
      return SRLDims(self.net.actor_dim, self.net.policy_feature_dim, self.net.action_dim)
    return SRLDims(self.net.critic_dim, self.net.value_feature_dim, self.net.action_dim)

  # ---- sharding
  def _state_shardings(self, state: TrainState):
    replicated = NamedSharding(self.mesh, P())
    env_sharded = NamedSharding(self.mesh, P("data"))
    return TrainState(
        learner=jax.tree.map(lambda _: replicated, state.learner),
        env_state=jax.tree.map(lambda _: env_sharded, state.env_state),
        iteration=replicated)

  def _constrain_envs(self, tree, axis: int):
    """Shard axis `axis` (the per-seed env axis) of every leaf over the mesh."""
    def constrain(x):
      spec = [None] * x.ndim
      spec[axis] = "data"
      return jax.lax.with_sharding_constraint(x, NamedSharding(self.mesh, P(*spec)))
    return jax.tree.map(constrain, tree)

  # ---- public run
  def run(self, state: TrainState, num_iterations: int,
          donate: bool = False) -> tuple[TrainState, dict]:
    """`num_iterations` train steps in one jitted call (compiled once per distinct
    count). With `donate` the input state's buffers are reused for the output (the
    caller must not read `state` afterwards; saves a copy of the env state per call).
    Returns (state, metrics) with metrics[key] of shape [num_seeds, n]:
      episode/return, episode/length, episode/count  (episodes finished this iteration;
        return and length are NaN when none finished), env/<metric> (per-step means of
        the env's metrics), reward/raw_mean, ppo/{policy_loss, value_loss, entropy, kl,
        clip_fraction, grad_norm, lr, action_std}, srl/{loss, active, <method aux>},
        learner/nonfinite_skips, iteration; with algorithm 'tsd' also
        tsd/{distill_loss, phase}."""
    num_iterations = int(num_iterations)
    if num_iterations < 1:
      raise ValueError(f"Trainer.run: num_iterations got {num_iterations}; allowed: >= 1")
    key = (num_iterations, bool(donate))
    if key not in self._run_cache:
      shardings = self._state_shardings(state)
      self._run_cache[key] = jax.jit(
          functools.partial(self._run, num_iterations=num_iterations),
          in_shardings=(shardings,), out_shardings=(shardings, None),
          donate_argnums=(0,) if donate else ())
    return self._run_cache[key](state)

  def _run(self, state, num_iterations):
    state, metrics = jax.lax.scan(lambda s, _: self.train_step(s), state, None,
                                  length=num_iterations)
    return state, jax.tree.map(lambda m: jnp.swapaxes(m, 0, 1), metrics)

  # ---- one iteration
  def train_step(self, state: TrainState) -> tuple[TrainState, dict]:
    """One PPO(+SRL) iteration for all seeds; pure, traced inside `run`'s jit."""
    if not self.is_tsd:
      return self._ppo_step(state)
    # TSD: one rollout (teacher samples in phase 1, the student acts in phase 2; a
    # traced switch so the env step compiles once), then lax.cond over the updates.
    teacher_phase = state.iteration < int(self.config.tsd.teacher_iterations)
    learner, env_state, traj, last_obs = self._rollout(state, student_acts=~teacher_phase)

    def teacher_update(args):
      learner, traj, last_obs = args
      learner, metrics = self._ppo_update(state, learner, traj, last_obs)
      return learner, {**metrics, "tsd/phase": jnp.zeros((self.num_seeds,))}

    def student_update(args):
      learner, traj, _ = args
      learner, metrics = jax.vmap(self._distill_update)(learner, traj)
      return learner, {**metrics, "tsd/phase": jnp.ones((self.num_seeds,))}

    learner, update_metrics = _cond_with_metrics(teacher_phase, teacher_update, student_update,
                                                 (learner, traj, last_obs))
    metrics = {**self._rollout_metrics(traj), **update_metrics}
    return self._next_state(state, learner, env_state, metrics)

  def _ppo_step(self, state):
    learner, env_state, traj, last_obs = self._rollout(state)
    learner, update_metrics = self._ppo_update(state, learner, traj, last_obs)
    metrics = {**self._rollout_metrics(traj), **update_metrics}
    return self._next_state(state, learner, env_state, metrics)

  def _ppo_update(self, state, learner, traj, last_obs):
    """GAE + epochs x minibatches for all seeds, with the SRL interval gate."""
    last_value = jax.vmap(lambda l, o: self.net.value(
        l.params, self.critic_input(self.normalize(l.obs_norm, o))))(state.learner, last_obs)
    on_branch = functools.partial(self._update_all, srl_on=True)
    off_branch = functools.partial(self._update_all, srl_on=False)
    args = (learner, traj, last_value)
    if self.method is None:
      return off_branch(args)
    if int(self.config.srl.interval) == 1:
      return on_branch(args)
    gate = state.iteration % int(self.config.srl.interval) == 0
    return _cond_with_metrics(gate, on_branch, off_branch, args)

  def _next_state(self, state, learner, env_state, metrics):
    metrics["iteration"] = jnp.full((self.num_seeds,), state.iteration, jnp.float32)
    return TrainState(learner=learner, env_state=env_state,
                      iteration=state.iteration + 1), metrics

  # ---- rollout
  def _seed_view(self, tree):
    """[S*N, ...] -> [S, N, ...] (env axis sharded)."""
    tree = jax.tree.map(lambda x: x.reshape((self.num_seeds, self.num_envs) + x.shape[1:]), tree)
    return self._constrain_envs(tree, axis=1)

  def _act(self, learner, obs, rng, student_acts):
    """Per seed: raw obs dict [N, ...] -> (action, log_prob, mean, value). The PPO
    policy samples; with `student_acts` (tsd phase 2) the student's mean action is
    taken instead (DAgger data collection)."""
    nobs = self.normalize(learner.obs_norm, obs)
    mean = self.net.policy_mean(learner.params, self.actor_input(nobs))
    log_std = learner.params["log_std"]
    action = mean + jnp.exp(log_std) * jax.random.normal(rng, mean.shape)
    log_prob = ppo.gaussian_log_prob(action, mean, log_std)
    if student_acts is not None:
      student = self.student_net.policy_mean(learner.student, nobs["state"])
      action = jnp.where(student_acts, student, action)
    value = self.net.value(learner.params, self.critic_input(nobs))
    return action, log_prob, mean, value

  def rollout(self, state: TrainState):
    """The training rollout alone (for benchmarks): (learner, env_state, traj, last_obs)."""
    return self._rollout(state)

  def update(self, state: TrainState, learner, traj, last_obs):
    """The PPO(+SRL) update alone on a rollout's output (for benchmarks): (learner, metrics)."""
    return self._ppo_update(state, learner, traj, last_obs)

  def _rollout(self, state: TrainState, student_acts=None):
    """num_steps env steps for all seeds. Returns the learner (rng advanced), the env
    state, the trajectory (leaves [S, T, N, ...]) and the last observation [S, N]."""
    learner = state.learner
    rngs = jax.vmap(lambda k: jax.random.split(k, self.config.num_steps + 1))(learner.rng)
    learner = learner.replace(rng=rngs[:, 0])
    step_keys = jnp.swapaxes(rngs[:, 1:], 0, 1)  # [T, S, 2]
    want_next_priv = (self.method is not None and self.method.name == "pvp"
                      and self.method.next_step_privileged)

    def step(env_state, key):
      obs = self._seed_view(env_state.obs)
      action, log_prob, mean, value = jax.vmap(
          functools.partial(self._act, student_acts=student_acts))(learner, obs, key)
      next_state = self.wrapped_env.step(
          env_state, action.reshape((self.num_seeds * self.num_envs,) + action.shape[2:]))
      final_obs = self._seed_view(next_state.info["final_obs"])
      final_value = jax.vmap(lambda l, o: self.net.value(
          l.params, self.critic_input(self.normalize(l.obs_norm, o))))(learner, final_obs)
      episode = next_state.info["episode_metrics"]
      record = dict(
          obs=obs, action=action, log_prob=log_prob, mean=mean, value=value,
          reward=self._seed_view(next_state.reward), done=self._seed_view(next_state.done),
          truncation=self._seed_view(next_state.info["truncation"]),
          final_value=final_value,
          episode_return=self._seed_view(episode["sum_reward"]),
          episode_length=self._seed_view(episode["length"]),
          env_metrics=self._seed_view(next_state.metrics))
      if want_next_priv:
        record["next_obs"] = final_obs
      return next_state, record

    env_state, traj = jax.lax.scan(step, state.env_state, step_keys,
                                   unroll=int(self.config.rollout_unroll))
    traj = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), traj)  # [S, T, N, ...]
    traj = self._constrain_envs(traj, axis=2)
    return learner, env_state, traj, self._seed_view(env_state.obs)

  def _rollout_metrics(self, traj) -> dict:
    done = traj["done"]
    count = done.sum(axis=(1, 2))
    mean_at_done = lambda x: jnp.where(  # noqa: E731
        count > 0, (x * done).sum(axis=(1, 2)) / jnp.maximum(count, 1), jnp.nan)
    metrics = {"episode/return": mean_at_done(traj["episode_return"]),
               "episode/length": mean_at_done(traj["episode_length"]),
               "episode/count": count,
               "reward/raw_mean": traj["reward"].mean(axis=(1, 2))}
    for key, value in traj["env_metrics"].items():
      metrics[f"env/{key}"] = value.mean(axis=(1, 2))
    return metrics

  # ---- PPO (+SRL) update, per seed
  def _update_all(self, args, srl_on: bool):
    learner, traj, last_value = args
    return jax.vmap(functools.partial(self._update, srl_on=srl_on))(learner, traj, last_value)

  def _update(self, learner: LearnerState, traj: dict, last_value, srl_on: bool):
    cfg = self.config.ppo
    num_steps, num_envs = traj["done"].shape
    rewards = traj["reward"]
    if cfg.normalize_rewards:
      reward_norm, rewards = ppo.normalize_rewards(learner.reward_norm, rewards, traj["done"],
                                                   float(cfg.gamma))
      learner = learner.replace(reward_norm=reward_norm)
    if cfg.bootstrap_timeouts:
      rewards = bootstrap_timeouts(rewards, traj["truncation"], traj["final_value"],
                                   float(cfg.gamma))
    advantages, targets = compute_gae(rewards, traj["value"], traj["done"], last_value,
                                      float(cfg.gamma), float(cfg.gae_lambda))
    if cfg.normalize_advantages:
      advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

    nobs = self.normalize(learner.obs_norm, traj["obs"])
    encoder_inputs = {"policy_encoder": self.actor_input(nobs),
                      "value_encoder": self.critic_input(nobs)}
    flat = lambda x: x.reshape((num_steps * num_envs,) + x.shape[2:])  # noqa: E731
    log_std = learner.params["log_std"]
    samples = ppo.PPOBatch(
        actor_obs=flat(encoder_inputs["policy_encoder"]),
        critic_obs=flat(encoder_inputs["value_encoder"]),
        action=flat(traj["action"]), log_prob=flat(traj["log_prob"]), mean=flat(traj["mean"]),
        log_std=jnp.broadcast_to(log_std, (num_steps * num_envs,) + log_std.shape),
        value=flat(traj["value"]), advantage=flat(advantages), target=flat(targets))
    srl_data = None
    if srl_on and self.method is not None:
      next_nobs = self.normalize(learner.obs_norm, traj["next_obs"]) if "next_obs" in traj else None
      srl_data = self._srl_data(nobs, encoder_inputs[self.encoder_key], traj, next_nobs)

    def minibatch(learner, idx, key):
      return self._minibatch_update(learner, samples, srl_data, idx, key, num_envs, srl_on)

    learner, stats = _epochs(learner, minibatch, num_steps * num_envs, int(cfg.num_epochs),
                             int(cfg.num_minibatches))
    if self.config.normalize_observations:
      learner = learner.replace(obs_norm=running_statistics.update(
          learner.obs_norm, traj["obs"], std_min_value=1e-2))
    metrics = _reduce_stats(stats)
    metrics["ppo/lr"] = learner.lr
    metrics["ppo/action_std"] = jnp.exp(learner.params["log_std"]).mean()
    metrics["srl/active"] = jnp.asarray(float(srl_on and self.method is not None))
    return learner, metrics

  def _srl_data(self, nobs, encoder_input, traj, next_nobs) -> dict:
    """Per-rollout SRL inputs [T, N, ...] (the minibatch gathers from them); encoder_input
    is the target encoder's PPO input [T, N, D]. Inputs equal to it are not stored for
    the minibatch (see shared_input_keys); SPR's windows gather from it. PvP's other
    views differ from it only in the slot: only the slot's values [T, N, k] are stored."""
    data = {}
    if self.method.name == "pvp" and "view_full" not in shared_input_keys(
        self.method, self.encoder_key):
      # Same-time pairing by default; the reference code's o_t with priv_{t+1} on option.
      priv_source = (next_nobs["privileged_state"] if self.method.next_step_privileged
                     else nobs["privileged_state"])
      data["privileged_part"] = priv_source[..., self.pvp_indices]
    if self.method.sequence_horizon:   # SPR's windows over x and action
      data.update(x=encoder_input, action=traj["action"], done=traj["done"],
                  valid=window_valid(traj["done"], self.method.sequence_horizon))
    return data

  def srl_rows(self, minibatch_size: int) -> int:
    """How many samples of a minibatch the SRL loss sees (data proportion p): p B rounded
    to a multiple of SRL_ROW_ALIGN where the minibatch has that many. The rows are the
    contracting dimension of the SRL layers' weight gradients, and GPU GEMMs slow down
    when it is not a multiple of their tile: SimSiam's learner part at p = 0.15 of an
    Oli minibatch took 15.2 ms an iteration on 4915 rows, 9.0 on 4920 and 5.8 on 4992
    (H100, docs/benchmarks.md)."""
    p = float(self.config.srl.data_proportion)
    if p >= 1.0 or minibatch_size < SRL_ROW_ALIGN:
      return max(1, round(p * minibatch_size))
    aligned = round(p * minibatch_size / SRL_ROW_ALIGN) * SRL_ROW_ALIGN
    return min(max(aligned, SRL_ROW_ALIGN), minibatch_size)

  def _srl_batch(self, srl_data, encoder_input, idx, num_envs) -> dict:
    """The method's batch for the minibatch's first len(idx) samples (idx: their rollout
    indices; encoder_input: the whole minibatch's PPO input). Keys equal to the PPO input
    get that very array (its first rows when idx is shorter), PvP's other views SlotViews
    of it (the slot replaced by the privileged part or by zeros), so `_srl_encode` can
    hand the method features of the PPO forward."""
    horizon = self.method.sequence_horizon
    t, n = idx // num_envs, idx % num_envs
    shared = shared_input_keys(self.method, self.encoder_key)
    rows = idx.shape[0]
    shared_input = encoder_input if rows == encoder_input.shape[0] else encoder_input[:rows]
    batch = {key: shared_input for key in self.method.batch_keys if key in shared}
    if self.method.name == "pvp":
      cols = self.pvp_columns
      if "view_full" not in shared:
        batch["view_full"] = SlotView(encoder_input, srl_data["privileged_part"][t, n], cols)
      if "view_masked" not in shared:
        batch["view_masked"] = SlotView(
            encoder_input, jnp.zeros((rows, len(cols)), encoder_input.dtype), cols)
    if horizon:
      num_steps = srl_data["done"].shape[0]
      ts = jnp.clip(t[:, None] + jnp.arange(horizon + 1)[None], 0, num_steps - 1)
      batch["seq_x"] = srl_data["x"][ts, n[:, None]]
      batch["seq_action"] = srl_data["action"][ts[:, :horizon], n[:, None]]
      batch["seq_valid"] = srl_data["valid"][t, n]
    return batch

  def _minibatch_update(self, learner: LearnerState, samples, srl_data, idx, key,
                        num_envs: int, srl_on: bool):
    cfg = self.config.ppo
    batch = jax.tree.map(lambda x: x[idx], samples)
    use_srl = srl_on and self.method is not None
    srl_batch = (self._srl_batch(srl_data, _encoder_inputs(batch)[self.encoder_key],
                                 idx[:self.srl_rows(idx.shape[0])], num_envs)
                 if use_srl else None)
    srl_params = learner.srl.params if use_srl else None
    loss_fn = functools.partial(self._loss, srl_extra=learner.srl.extra if use_srl else None,
                                batch=batch, srl_batch=srl_batch, rng=key)
    (total, (losses, srl_loss, extra, aux)), (grads, srl_grads) = jax.value_and_grad(
        loss_fn, argnums=(0, 1), has_aux=True)(learner.params, srl_params)
    grad_norm = optax.tree.norm(grads)  # inf / nan when any gradient is: skip the update
    finite = (jnp.isfinite(total) & jnp.isfinite(grad_norm)
              & jnp.isfinite(optax.tree.norm(srl_grads)))

    lr = learner.lr
    if cfg.lr_schedule == "adaptive":
      lr = ppo.adaptive_lr(lr, losses["kl"], float(cfg.desired_kl), float(cfg.lr_factor),
                           float(cfg.lr_min), float(cfg.lr_max))
    updates, opt_state = self.optimizer.update(grads, ppo.with_lr(learner.opt_state, lr),
                                               learner.params)
    new = learner.replace(params=optax.apply_updates(learner.params, updates),
                          opt_state=opt_state, lr=lr)
    if use_srl:
      srl_updates, srl_opt_state = self.srl_optimizer.update(
          srl_grads, ppo.with_lr(learner.srl_opt_state, lr), srl_params)
      new_srl_params = optax.apply_updates(srl_params, srl_updates)
      new_extra = self.method.post_update(extra, new_srl_params, new.params[self.encoder_key])
      new = new.replace(srl=SRLState(params=new_srl_params, extra=new_extra),
                        srl_opt_state=srl_opt_state)
    learner = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, learner)

    stats = {f"ppo/{k}": v for k, v in losses.items()}
    stats["ppo/grad_norm"] = grad_norm
    stats["ppo/total_loss"] = total
    stats["learner/nonfinite_skips"] = 1.0 - finite.astype(jnp.float32)
    if use_srl:
      stats["srl/loss"] = srl_loss
      stats.update({f"srl/{k}": v for k, v in aux.items()})
    return learner, stats

  def _loss(self, params, srl_params, srl_extra, batch: ppo.PPOBatch, srl_batch, rng):
    """PPO loss of a minibatch, plus coef * SRL loss unless srl_batch is None (built by
    `_srl_batch` from this `batch`). Returns (total, (ppo losses, srl loss, SRL extra,
    SRL aux)). The target encoder's PPO forward also gives the SlotViews' features."""
    cfg = self.config.ppo
    name = self.encoder_key
    inputs = _encoder_inputs(batch)
    views = [v for v in (srl_batch or {}).values() if isinstance(v, SlotView)]
    features, view_features = {}, []
    for k, x in inputs.items():
      if k == name and views:   # one pass for the PPO input and the SRL views
        features[k], view_features = self.net.encode_with_views(k, params[k], x, views)
      else:
        features[k] = self.net.encode(k, params[k], x)
    mean = self.net.policy_head(params, features["policy_encoder"])
    value = self.net.value_head(params, features["value_encoder"])
    losses = ppo.ppo_losses(mean, params["log_std"], value, batch, float(cfg.clip_eps),
                            float(cfg.value_clip))
    total = ppo.ppo_total_loss(losses, float(cfg.value_coef), float(cfg.entropy_coef))
    extra, aux = None, {}
    srl_loss = jnp.zeros(())
    if srl_batch is not None:
      known = [(inputs[name], features[name]), *zip(views, view_features)]
      shared = [srl_batch[k] for k in shared_input_keys(self.method, name) if k in srl_batch]
      if shared and shared[0] is not inputs[name]:   # data proportion < 1: its first rows
        known.append((shared[0], features[name][:shared[0].shape[0]]))
      encode = self._srl_encode(params[name], known)
      srl_loss, (extra, aux) = self.method.loss(
          srl_params, srl_extra, encode, params[name], srl_batch, rng)
      total = total + float(self.config.srl.coef) * srl_loss
    return total, (losses, srl_loss, extra, aux)

  def _srl_encode(self, encoder_params, known) -> Callable:
    """The SRL target encoder. On the online params and an input of `known` ((input,
    features) pairs of the PPO forward: its PPO input, or its first rows, and SlotViews
    of it, the same objects as in `_srl_batch`) it returns those features: the encoder
    then runs and backpropagates once for both losses instead of once per input. Other
    calls (other params, other inputs) encode the materialised input."""
    def encode(params, x):
      if params is encoder_params:
        for key, features in known:
          if x is key:
            return features
      if isinstance(x, SlotView):
        x = x.materialize()
      return self.net.encode(self.encoder_key, params, x)
    return encode

  # ---- tsd phase 2, per seed
  def _distill_update(self, learner: LearnerState, traj: dict):
    nobs = self.normalize(learner.obs_norm, traj["obs"])  # statistics frozen in phase 2
    num_steps, num_envs = traj["done"].shape
    flat = lambda x: x.reshape((num_steps * num_envs,) + x.shape[2:])  # noqa: E731
    proprio = flat(nobs["state"])
    teacher_action = self.net.policy_mean(learner.params, flat(self.actor_input(nobs)))

    def minibatch(learner, idx, key):
      del key
      loss, grads = jax.value_and_grad(functools.partial(tsd.distill_loss, self.student_net))(
          learner.student, proprio[idx], teacher_action[idx])
      finite = jnp.isfinite(loss) & jnp.isfinite(optax.tree.norm(grads))
      updates, opt_state = self.student_optimizer.update(grads, learner.student_opt_state,
                                                         learner.student)
      new = learner.replace(student=optax.apply_updates(learner.student, updates),
                            student_opt_state=opt_state)
      learner = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, learner)
      return learner, {"tsd/distill_loss": loss,
                       "learner/nonfinite_skips": 1.0 - finite.astype(jnp.float32)}

    learner, stats = _epochs(learner, minibatch, num_steps * num_envs,
                             int(self.config.tsd.num_epochs), int(self.config.tsd.num_minibatches))
    return learner, {**_reduce_stats(stats), "ppo/lr": learner.lr}

  # ---- deployment
  def deploy_params(self, state: TrainState, seed: int = 0) -> dict:
    """What the deployed policy needs, for seed `seed`: actor params (+ proprio
    normaliser mean/std when observation normalisation is on). A plain dict pytree."""
    if not 0 <= seed < self.num_seeds:
      raise ValueError(f"deploy_params: seed got {seed}; allowed: 0..{self.num_seeds - 1}")
    learner = jax.tree.map(lambda x: x[seed], state.learner)
    if self.is_tsd:
      actor = learner.student
    else:
      actor = {"policy_encoder": learner.params["policy_encoder"],
               "policy_head": learner.params["policy_head"]}
    out = {"actor": actor}
    if learner.obs_norm is not None:
      out["obs_mean"] = learner.obs_norm.mean["state"]
      out["obs_std"] = learner.obs_norm.std["state"]
    return out

  def policy_fn(self, params: dict) -> Callable[[jax.Array], jax.Array]:
    """Deterministic policy: raw proprio obs [..., n] -> mean action [..., A]. With PvP
    the privileged slot of the actor input is zero-filled, as in training rollouts."""
    net = self.student_net if self.is_tsd else self.net
    slot = self.pvp_slot_size

    def act(proprio):
      x = proprio
      if "obs_mean" in params:
        x = (x - params["obs_mean"]) / params["obs_std"]
      if slot:
        x = jnp.concatenate([x, jnp.zeros(x.shape[:-1] + (slot,), x.dtype)], axis=-1)
      return net.policy_mean(params["actor"], x)
    return act


# --------------------------------------------------------------------------- helpers


def shared_input_keys(method: SRLMethod, encoder_key: str) -> tuple[str, ...]:
  """SRL batch keys whose value is the target encoder's PPO input: 'x' always, PvP's
  masked view [o ; 0] for the policy encoder, its full view s_t for the value encoder
  (same-step pairing). PvP's other views are SlotViews of it (see `_srl_batch`)."""
  keys = ["x"]
  if method.name == "pvp":
    if encoder_key == "policy_encoder":
      keys.append("view_masked")
    elif not method.next_step_privileged:
      keys.append("view_full")
  return tuple(keys)


def _encoder_inputs(batch: ppo.PPOBatch) -> dict:
  """The minibatch's encoder inputs by encoder name (the batch's own arrays: the SRL
  batch refers to them by identity)."""
  return {"policy_encoder": batch.actor_obs, "value_encoder": batch.critic_obs}


def _reduce_stats(stats: dict) -> dict:
  """Minibatch stats [E, M] -> scalars: skips are summed; the rest averaged over the
  minibatches whose update was applied (skipped ones are NaN-ed out)."""
  skipped = stats["learner/nonfinite_skips"] > 0
  out = {"learner/nonfinite_skips": stats["learner/nonfinite_skips"].sum()}
  for key, value in stats.items():
    if key != "learner/nonfinite_skips":
      out[key] = jnp.nanmean(jnp.where(skipped, jnp.nan, value))
  return out


def _epochs(learner, minibatch_fn, batch_size: int, num_epochs: int, num_minibatches: int):
  """lax.scan over epochs x minibatches of a fresh permutation per epoch.
  minibatch_fn(learner, idx[B], key) -> (learner, stats); returns stats [E, M]."""
  rng, key = jax.random.split(learner.rng)
  learner = learner.replace(rng=rng)
  size = batch_size // num_minibatches

  def epoch(learner, key):
    k_perm, k_mb = jax.random.split(key)
    perm = jax.random.permutation(k_perm, batch_size)[:size * num_minibatches]
    idx = perm.reshape(num_minibatches, size)
    keys = jax.random.split(k_mb, num_minibatches)
    return jax.lax.scan(lambda l, x: minibatch_fn(l, x[0], x[1]), learner, (idx, keys))

  return jax.lax.scan(epoch, learner, jax.random.split(key, num_epochs))


def _cond_with_metrics(pred, true_fn, false_fn, operand):
  """lax.cond whose branches return (state, metrics) with different metric keys: a key
  missing from one branch is filled with zeros there."""
  shapes_t = jax.eval_shape(true_fn, operand)[1]
  shapes_f = jax.eval_shape(false_fn, operand)[1]
  keys = sorted(set(shapes_t) | set(shapes_f))
  shapes = {**shapes_f, **shapes_t}

  def complete(fn):
    def wrapped(x):
      state, metrics = fn(x)
      return state, {k: metrics[k].astype(shapes[k].dtype) if k in metrics
                     else jnp.zeros(shapes[k].shape, shapes[k].dtype) for k in keys}
    return wrapped

  return jax.lax.cond(pred, complete(true_fn), complete(false_fn), operand)


# --------------------------------------------------------------------------- factory


def make_trainer(config: ml_collections.ConfigDict, env=None) -> Trainer:
  """Validates `config`, builds the env (from config.env when `env` is None), the
  networks, the SRL method and the device mesh."""
  import envs as env_registry  # noqa: PLC0415 (keeps pvp_jax importable without envs)

  config = validate(with_method_defaults(config))
  devices = jax.local_devices()
  num_devices = len(devices) if config.num_devices == -1 else int(config.num_devices)
  if env is None:
    overrides = config.env.overrides
    overrides = overrides.to_dict() if hasattr(overrides, "to_dict") else dict(overrides)
    if overrides.get("physics", {}).get("impl") == "auto":   # it depends on num_devices too
      from envs import velocity  # noqa: PLC0415
      impl = velocity.resolve_impl("auto", jax.default_backend(), velocity.warp_installed(),
                                   num_devices)
      overrides["physics"] = {**overrides["physics"], "impl": impl}
    env = env_registry.make(config.env.name, **overrides)
  episode_length = int(config.env.episode_length)
  if episode_length == -1:
    episode_length = getattr(env, "episode_length", None)
    if not isinstance(episode_length, int) or episode_length < 1:
      raise ValueError("config key 'env.episode_length' is -1 but the env has no integer "
                       "`episode_length` attribute; set env.episode_length >= 1")
  sizes = env.observation_size
  if not isinstance(sizes, dict) or set(sizes) < {"state", "privileged_state"}:
    raise ValueError(f"env {config.env.name!r}: observation_size must be a dict with "
                     f"'state' and 'privileged_state'; got {sizes!r}")
  proprio_dim = int(np.prod(sizes["state"]))
  privileged_dim = int(np.prod(sizes["privileged_state"]))

  if num_devices > len(devices):
    raise ValueError(f"config key 'num_devices' got {num_devices}; allowed: -1 or 1.."
                     f"{len(devices)} (local devices)")
  if config.num_envs % num_devices:
    raise ValueError(f"config key 'num_envs' got {config.num_envs}; allowed: a multiple of "
                     f"the number of devices ({num_devices})")
  if num_devices > 1 and physics_impl(env) == "warp":
    raise ValueError(f"config key 'num_devices' got {num_devices}; allowed with the env's "
                     "physics.impl='warp': 1 (MuJoCo Warp's contact pool is one array for "
                     "the whole batch, which is not sharded)")
  mesh = Mesh(np.array(devices[:num_devices]), ("data",))

  method = (make_method(config.srl, int(config.network.matmul_align),
                        str(config.network.compute_dtype))
            if config.algorithm == "ppo" else None)
  pvp_indices = None
  if method is not None and method.name == "pvp":
    pvp_indices = privileged_indices(env.obs_layout["privileged_state"],
                                     tuple(config.srl.pvp.privileged_terms))
  slot = len(pvp_indices) if (pvp_indices is not None
                              and config.srl.target_encoder == "policy") else 0
  if config.algorithm == "tsd":
    actor_dim = privileged_dim
  else:
    actor_dim = proprio_dim + slot
  critic_dim = proprio_dim if config.symmetric_critic else privileged_dim
  net = make_actor_critic(config.network, actor_dim, critic_dim, int(env.action_size))
  student_net = tsd.student_network(net, proprio_dim) if config.algorithm == "tsd" else None

  trainer = Trainer(config=config, env=env,
                    wrapped_env=wrap_env(env, episode_length,
                                         int(config.num_seeds) * int(config.num_envs),
                                         int(config.seed)),
                    net=net, method=method, mesh=mesh, proprio_dim=proprio_dim,
                    privileged_dim=privileged_dim, pvp_indices=pvp_indices,
                    student_net=student_net)
  return trainer
