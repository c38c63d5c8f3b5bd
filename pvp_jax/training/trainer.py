"""The Trainer: the state's initialisation, one jitted program per chunk of iterations
(`run`), one iteration (`train_step`), and the deployed policy. The rollout, the PPO
(+SRL) update, the SRL batch assembly and the student update are its parts (rollout.py,
ppo_update.py, srl_batch.py, distill.py); `make_trainer` (factory.py) builds it."""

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
from brax.training.acme import running_statistics
from jax.sharding import Mesh

from pvp_jax import ppo, tsd
from pvp_jax.networks import ActorCritic
from pvp_jax.srl import SRLDims, SRLMethod
from pvp_jax.training import mesh as mesh_lib
from pvp_jax.training.distill import Distill
from pvp_jax.training.ppo_update import PPOUpdate, cond_with_metrics
from pvp_jax.training.rollout import Rollout
from pvp_jax.training.srl_batch import SRLBatch
from pvp_jax.training.state import LearnerState, TrainState


@dataclasses.dataclass
class Trainer(Rollout, PPOUpdate, SRLBatch, Distill):
  """Built by `make_trainer`; see the package docstring for the API."""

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
  # Blocks of contiguous envs a minibatch draws equal shares from: 1 (ppo.shuffle
  # 'global'), or the mesh's device count ('device'; see minibatches.py).
  shuffle_blocks: int = 1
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
    """Fresh state for all seeds; seed i's networks and envs come from split(rng)[i].
    One program with the state's shardings, so that in a run of several processes each
    builds the envs of its own devices (every process passes the same rng)."""
    if rng is None:
      rng = jax.random.PRNGKey(int(self.config.seed))
    if not isinstance(rng, jax.core.Tracer):   # traced by jax.eval_shape (policy files)
      rng = np.asarray(rng)
    return self._init_program(rng)(rng)

  def _init_program(self, rng):
    if "init" not in self._run_cache:
      shardings = self._state_shardings(jax.eval_shape(self._init_state, rng))
      self._run_cache["init"] = jax.jit(self._init_state,
                                        in_shardings=mesh_lib.replicated(self.mesh),
                                        out_shardings=shardings)
    return self._run_cache["init"]

  def _init_state(self, rng) -> TrainState:
    # Seed k of the split is the same key for every split size, so a run with
    # seed_offset=3 and num_seeds=2 trains what seeds 3 and 4 of a 5-seed run train.
    offset = int(self.config.seed_offset)
    seed_keys = jax.random.split(rng, offset + self.num_seeds)[offset:]
    return TrainState(learner=jax.vmap(self._init_learner)(seed_keys),
                      env_state=self._reset_envs(seed_keys), iteration=jnp.zeros((), jnp.int32))

  def _reset_envs(self, seed_keys: jax.Array) -> EnvState:
    env_keys = jax.vmap(lambda k: jax.random.split(jax.random.fold_in(k, 7), self.num_envs))(
        seed_keys).reshape(self.num_seeds * self.num_envs, -1)
    return self.wrapped_env.reset(self._constrain_envs(env_keys, axis=0))

  def _init_learner(self, rng) -> LearnerState:
    k_net, k_srl, k_student, k_rng = jax.random.split(rng, 4)
    params = self.net.init(k_net)
    lr = jnp.asarray(self.config.ppo.learning_rate, jnp.float32)
    fields = dict(params=params, opt_state=self.optimizer.init(params), lr=lr, rng=k_rng)
    if self.config.normalize_observations:
      spec = {"state": jnp.zeros((self.proprio_dim,)),
              "privileged_state": jnp.zeros((self.privileged_dim,))}
      fields["obs_norm"] = ppo.running_statistics_init(spec)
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
    return mesh_lib.state_shardings(self.mesh, state)

  def _constrain_envs(self, tree, axis: int):
    return mesh_lib.constrain_envs(self.mesh, tree, axis)

  def _constrain_blocks(self, tree):
    """Sample blocks [D, ...] or a minibatch [D * b, ...] of them: one device's share
    per block, when minibatches are drawn per device."""
    return self._constrain_envs(tree, axis=0) if self.shuffle_blocks > 1 else tree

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
    return self._run_program(state, num_iterations, donate)(state)

  def _run_program(self, state, num_iterations: int, donate: bool):
    num_iterations = int(num_iterations)
    if num_iterations < 1:
      raise ValueError(f"Trainer.run: num_iterations got {num_iterations}; allowed: >= 1")
    key = (num_iterations, bool(donate))
    if key not in self._run_cache:
      shardings = self._state_shardings(state)
      self._run_cache[key] = jax.jit(
          functools.partial(self._run, num_iterations=num_iterations),
          in_shardings=(shardings,),
          out_shardings=(shardings, mesh_lib.replicated(self.mesh)),  # metrics on every process
          donate_argnums=(0,) if donate else ())
    return self._run_cache[key]

  def compile(self, num_iterations: int, donate: bool = False) -> None:
    """Compiles `init` and a `run` of `num_iterations` from shapes alone: no env is
    reset and nothing trains. With JAX's persistent compilation cache on, a later
    process that runs the same config loads both instead of compiling them (the sweep
    launcher compiles its next point this way while a point trains)."""
    rng = jax.ShapeDtypeStruct((2,), jnp.uint32)  # jax.random.PRNGKey's
    init = self._init_program(rng).lower(rng)
    init.compile()
    # The state's shapes from the lowered init, not from another trace of it: a program's
    # text (and so its cache key) depends on what this process traced before it.
    state = init.out_info
    self._run_program(state, num_iterations, donate).lower(state).compile()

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

    learner, update_metrics = cond_with_metrics(teacher_phase, teacher_update, student_update,
                                                (learner, traj, last_obs))
    metrics = {**self._rollout_metrics(traj), **update_metrics}
    return self._next_state(state, learner, env_state, metrics)

  def _ppo_step(self, state):
    learner, env_state, traj, last_obs = self._rollout(state)
    learner, update_metrics = self._ppo_update(state, learner, traj, last_obs)
    metrics = {**self._rollout_metrics(traj), **update_metrics}
    return self._next_state(state, learner, env_state, metrics)

  def _next_state(self, state, learner, env_state, metrics):
    metrics["iteration"] = jnp.full((self.num_seeds,), state.iteration, jnp.float32)
    return TrainState(learner=learner, env_state=env_state,
                      iteration=state.iteration + 1), metrics

  # ---- parts alone (for benchmarks)
  def rollout(self, state: TrainState):
    """The training rollout alone: (learner, env_state, traj, last_obs)."""
    return self._rollout(state)

  def update(self, state: TrainState, learner, traj, last_obs):
    """The PPO(+SRL) update alone on a rollout's output: (learner, metrics)."""
    return self._ppo_update(state, learner, traj, last_obs)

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
