"""The training state: one learner per seed (leading seed axis) and the env batch."""

from __future__ import annotations

from typing import Any

import jax
from brax.envs.base import State as EnvState
from flax import struct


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
