"""The fused PPO + SRL training core: one jitted program per chunk of iterations.

  trainer = make_trainer(config, env=None)       # env built from config.env when None
  state = trainer.init(rng=None)                  # rng None: PRNGKey(config.seed)
  state, metrics = trainer.run(state, n)          # n iterations in one jitted lax.scan
  trainer.compile(n)                              # init and run(n) compiled, nothing run
  act = trainer.policy_fn(trainer.deploy_params(state, seed=0))
  action = act(proprio_obs)                       # deterministic, raw proprio in

`metrics` is a dict of arrays [num_seeds, n] (see `Trainer.run`). One iteration
(`Trainer.train_step`) = rollout (rollout.py: lax.scan over num_steps of the vmapped env,
env_wrappers.py) -> reward normalisation -> time-out bootstrap -> GAE -> epochs x
minibatches of PPO (+SRL) updates (ppo_update.py, minibatches.py, the SRL batch in
srl_batch.py; the tsd student in distill.py). All seeds run in one program: the learner
state (state.py) carries a leading seed axis and is vmapped; the env batch is flat
[num_seeds * num_envs] (so a domain-randomised env gives every seed its own slice of
models). Data parallel over devices: mesh.py.
"""

from pvp_jax.training.env_wrappers import (FinalObsWrapper, episode_length, physics_impl,
                                           stagger_episodes, wrap_env)
from pvp_jax.training.factory import make_trainer
from pvp_jax.training.srl_batch import SRL_ROW_ALIGN, shared_input_keys
from pvp_jax.training.srl_batch import _encoder_inputs  # noqa: F401 (tests build SRL batches)
from pvp_jax.training.state import LearnerState, TrainState
from pvp_jax.training.trainer import Trainer

__all__ = ["FinalObsWrapper", "LearnerState", "SRL_ROW_ALIGN", "TrainState", "Trainer",
           "episode_length", "make_trainer", "physics_impl", "shared_input_keys",
           "stagger_episodes", "wrap_env"]
