"""Training configuration: `default_config()` (paper hyperparameters) and `validate`.

Every value a user can set is checked by `validate`, which names the key, the value and
what is allowed, so a wrong sweep entry fails before anything compiles.
"""

from __future__ import annotations

import copy
import json
from typing import Any, Iterable

import ml_collections
from ml_collections import config_dict

SRL_METHODS = ("none", "pvp", "simsiam", "spr", "vae")
# srl.method on the command line also takes 'tsd' (teacher-student distillation), which
# `resolve` turns into algorithm='tsd' with no SRL term.
CLI_METHODS = SRL_METHODS + ("tsd",)
# The paper's per-method lambda (appendix: PvP, SimSiam, SPR 0.5; VAE 0.1), used when
# srl.coef is left unset.
DEFAULT_SRL_COEF = {"none": 0.0, "pvp": 0.5, "simsiam": 0.5, "spr": 0.5, "vae": 0.1}
WANDB_MODES = ("online", "offline", "disabled")
CPU_FALLBACK_NUM_ENVS = 32
CPU_FALLBACK_NUM_ITERATIONS = 50
ALGORITHMS = ("ppo", "tsd")
TARGET_ENCODERS = ("policy", "value")
# Each augmentation and the srl.augment settings it reads (pvp_jax/srl/augmentations.py).
AUGMENT_KEYS = {"random_masking": ("mask_prob",), "gaussian_noise": ("noise_std",),
                "random_amplitude_scaling": ("scale_low", "scale_high"), "identity": ()}
AUGMENTATIONS = tuple(AUGMENT_KEYS)
LR_SCHEDULES = ("adaptive", "fixed")
# ppo.shuffle: 'global' draws each minibatch from the whole rollout; 'device' from each
# device's own envs (equal shares), so the minibatch gather stays on the device.
SHUFFLES = ("global", "device")
COMPUTE_DTYPES = ("float32", "bfloat16")
OVERRIDES_SEPARATOR = "__"  # between the key=value parts of `overrides_name`


def default_config() -> ml_collections.ConfigDict:
  """Paper defaults (appendix tables); tests shrink sizes, envs and steps."""
  c = ml_collections.ConfigDict()

  c.env = ml_collections.ConfigDict()
  c.env.name = "PointMass-Velocity"
  # Overrides of the task's own ConfigDict (see envs.make); a plain nested dict.
  c.env.overrides = ml_collections.ConfigDict()
  # Time-out in env steps for Brax's EpisodeWrapper; -1 takes `env.episode_length`.
  c.env.episode_length = -1
  # True: a fresh run starts each env's time-out clock at a random step of the episode
  # (rsl_rl's init_at_random_ep_len, which the authors' training script sets), so that the
  # time-outs are spread out from the start; False: every env starts at step 0
  c.env.random_episode_start = False

  c.algorithm = "ppo"           # 'ppo' (optionally + SRL) or 'tsd' (teacher-student)
  c.num_envs = 4096             # per seed, over all devices
  c.num_steps = 32              # env steps per env per iteration
  c.num_iterations = 30000      # used by the CLI; `Trainer.run` takes its own count
  c.num_seeds = 1               # seeds vmapped in one program
  c.seed = 0
  c.seed_offset = 0             # the index of this run's first seed among a point's seeds
  c.num_devices = -1            # -1: every device of every process (data parallel over envs)
  c.normalize_observations = False
  c.symmetric_critic = False    # critic sees the proprio state only
  c.rollout_unroll = 1          # lax.scan unroll of the rollout (a speed lever)

  c.network = ml_collections.ConfigDict()
  c.network.policy_encoder = (512, 256, 128)
  c.network.policy_head = (128,)
  c.network.value_encoder = (512, 256, 128)
  c.network.value_head = (128,)
  c.network.init_std = 1.0
  c.network.compute_dtype = "bfloat16"  # matmuls in bf16, params stay f32; or 'float32'
  c.network.matmul_align = 8     # zero-pad matmul inputs to a multiple of this; 1 = off

  c.ppo = ml_collections.ConfigDict()
  c.ppo.learning_rate = 1e-3
  c.ppo.lr_schedule = "adaptive"
  c.ppo.desired_kl = 0.01
  c.ppo.lr_factor = 1.5
  c.ppo.lr_min = 1e-5
  c.ppo.lr_max = 1e-2
  c.ppo.num_epochs = 5
  c.ppo.num_minibatches = 4
  c.ppo.gamma = 0.99
  c.ppo.gae_lambda = 0.95
  c.ppo.clip_eps = 0.2
  c.ppo.value_clip = 0.2        # <= 0 turns value clipping off
  c.ppo.value_coef = 1.0
  c.ppo.entropy_coef = 0.01
  c.ppo.max_grad_norm = 0.5
  c.ppo.normalize_advantages = True
  c.ppo.normalize_rewards = True
  c.ppo.bootstrap_timeouts = True
  c.ppo.shuffle = "global"      # or 'device': minibatches from each device's envs (SHUFFLES)

  c.srl = ml_collections.ConfigDict()
  c.srl.method = "none"
  c.srl.coef = config_dict.placeholder(float)  # lambda; unset: the method's paper value
  c.srl.interval = 1            # T: SRL on in iterations where iteration % T == 0
  c.srl.data_proportion = 1.0   # p: the SRL loss sees a random p of each minibatch (a
                                # multiple of 128 rows: Trainer.srl_rows)
  c.srl.target_encoder = "policy"
  c.srl.augment = ml_collections.ConfigDict()
  c.srl.augment.mask_prob = 0.1
  c.srl.augment.noise_std = 1.0
  c.srl.augment.scale_low = 0.6
  c.srl.augment.scale_high = 1.2
  c.srl.pvp = ml_collections.ConfigDict()
  c.srl.pvp.privileged_terms = ("base_lin_vel",)
  c.srl.pvp.next_step_privileged = False  # reference-code pairing o_t with priv_{t+1}
  c.srl.pvp.predictor_hidden = 512
  c.srl.pvp.loss_scale = 0.5
  c.srl.simsiam = ml_collections.ConfigDict()
  c.srl.simsiam.augmentations = ("random_masking", "identity")
  c.srl.simsiam.predictor_hidden = 512
  c.srl.simsiam.loss_scale = 0.5
  c.srl.spr = ml_collections.ConfigDict()
  c.srl.spr.horizon = 5
  c.srl.spr.tau = 0.99
  c.srl.spr.augmentation = "gaussian_noise"
  c.srl.spr.transition_hidden = 512
  c.srl.spr.projector_dim = 256
  c.srl.spr.average_over_horizon = False
  c.srl.vae = ml_collections.ConfigDict()
  c.srl.vae.latent_dim = 128
  c.srl.vae.decoder_hidden = (256, 256)
  c.srl.vae.beta = 1.0

  c.tsd = ml_collections.ConfigDict()
  c.tsd.teacher_iterations = 1000   # phase 1 length; phase 2 (distillation) after it
  c.tsd.student_lr = 1e-3
  c.tsd.num_epochs = 5
  c.tsd.num_minibatches = 4
  c.tsd.max_grad_norm = 1.0

  # Run settings read by the CLI (pvp_jax.train).
  c.log = ml_collections.ConfigDict()
  c.log.every = 10              # iterations per jitted host call (and per log write)
  c.log.tensorboard = True
  c.log.wandb = False
  c.log.wandb_project = "pvp_jax"
  c.log.wandb_mode = "offline"  # offline works without network; `wandb sync` later
  c.checkpoint = ml_collections.ConfigDict()
  c.checkpoint.every = 100      # iterations; a multiple of log.every
  c.checkpoint.keep = 3
  # False: checkpoints hold the learner only (G1, 8192 envs: about 10 MB instead of
  # 0.7 GB of env states), and a resume starts every env at a new episode, at a random
  # step of its time-out clock (train.start_state)
  c.checkpoint.env_state = True
  c.smoke = False               # shrink to a seconds-long CPU run (tests, CI, notebooks)
  c.cpu_fallback = True         # without a GPU, reduce envs/iterations (with a notice)
  c.distributed = distributed_defaults()
  return c


def distributed_defaults() -> ml_collections.ConfigDict:
  """Launch settings of a multi-process run (pvp_jax.distributed, docs/distributed.md):
  one process per host, all of them started with the same config. Unset (the defaults),
  they come from the scheduler's environment that jax.distributed.initialize reads
  (SLURM, Open MPI, ...) when it runs several processes, else the run is one process.
  Checked by `validate_distributed`, below."""
  d = ml_collections.ConfigDict()
  d.coordinator = ""            # "HOST:PORT" of process 0's coordinator; "": the scheduler's
  d.num_processes = -1          # -1: the scheduler's count, else 1
  d.process_id = -1             # this process's rank 0..num_processes-1; -1: the scheduler's
  d.initialization_timeout = 300  # seconds the processes wait for each other at the start
  d.heartbeat_timeout = 100     # seconds after which a silent process counts as dead
  return d


def validate_distributed(c: ml_collections.ConfigDict) -> None:
  """The `distributed` keys of `distributed_defaults`."""
  coordinator = _get(c, "distributed.coordinator")
  if not isinstance(coordinator, str):
    _fail("distributed.coordinator", coordinator, "'HOST:PORT' or '' (the scheduler's)")
  if coordinator:
    host, _, port = coordinator.rpartition(":")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
      _fail("distributed.coordinator", coordinator,
            "'HOST:PORT' with a port in 1..65535, or '' (the scheduler's)")
  num = _get(c, "distributed.num_processes")
  _int(c, "distributed.num_processes", what="-1 (the scheduler's) or an integer >= 1")
  if num == 0 or num < -1:
    _fail("distributed.num_processes", num, "-1 (the scheduler's) or an integer >= 1")
  rank = _get(c, "distributed.process_id")
  _int(c, "distributed.process_id", what="-1 (the scheduler's) or an integer >= 0")
  if rank < -1 or (num >= 1 and rank >= num):
    _fail("distributed.process_id", rank, "-1 (the scheduler's) or 0.."
          f"{num - 1 if num >= 1 else 'num_processes - 1'}")
  _int(c, "distributed.initialization_timeout", low=1, what="an integer >= 1 (seconds)")
  _int(c, "distributed.heartbeat_timeout", low=1, what="an integer >= 1 (seconds)")


class ConfigError(ValueError):
  """A configuration value outside what is allowed."""


def _fail(key: str, value: Any, allowed: str) -> None:
  raise ConfigError(f"config key {key!r} got {value!r}; allowed: {allowed}")


def _int(c, key: str, low: int | None = None, what: str = "") -> None:
  value = _get(c, key)
  if isinstance(value, bool) or not isinstance(value, int):
    _fail(key, value, "an integer" + (f" {what}" if what else ""))
  if low is not None and value < low:
    _fail(key, value, what or f"an integer >= {low}")


def _float(c, key: str, low: float | None = None, high: float | None = None,
           low_open: bool = False, what: str = "") -> None:
  value = _get(c, key)
  if isinstance(value, bool) or not isinstance(value, (int, float)):
    _fail(key, value, "a number" + (f" {what}" if what else ""))
  bad_low = low is not None and (value <= low if low_open else value < low)
  bad_high = high is not None and value > high
  if bad_low or bad_high:
    _fail(key, value, what or f"a number in {'(' if low_open else '['}{low}, {high}]")


def _choice(c, key: str, choices: Iterable[str]) -> None:
  value = _get(c, key)
  if value not in choices:
    _fail(key, value, f"one of {list(choices)}")


def _bool(c, key: str) -> None:
  value = _get(c, key)
  if not isinstance(value, bool):
    _fail(key, value, "True or False")


def _sizes(c, key: str) -> None:
  value = _get(c, key)
  if (not isinstance(value, (tuple, list)) or not value
      or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in value)):
    _fail(key, value, "a non-empty tuple of positive integers (layer sizes)")


def _get(c, key: str):
  node = c
  for part in key.split("."):
    if part not in node:
      raise ConfigError(f"config key {key!r} is missing")
    node = node[part]
  return node


def validate(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
  """Checks every training key; returns `config` so calls can be chained."""
  c = config
  if not isinstance(_get(c, "env.name"), str):
    _fail("env.name", c.env.name, "a registered task name (string)")
  _int(c, "env.episode_length", what="-1 (the env's own) or a positive integer")
  if c.env.episode_length == 0 or c.env.episode_length < -1:
    _fail("env.episode_length", c.env.episode_length, "-1 (the env's own) or an integer >= 1")
  _bool(c, "env.random_episode_start")
  _choice(c, "algorithm", ALGORITHMS)
  for key in ("num_envs", "num_steps", "num_iterations", "num_seeds"):
    _int(c, key, low=1)
  _int(c, "seed", low=0)
  _int(c, "seed_offset", low=0)
  _int(c, "num_devices", what="-1 (all devices) or an integer >= 1")
  if c.num_devices == 0 or c.num_devices < -1:
    _fail("num_devices", c.num_devices, "-1 (all devices) or an integer >= 1")
  _bool(c, "normalize_observations")
  _bool(c, "symmetric_critic")

  for key in ("policy_encoder", "policy_head", "value_encoder", "value_head"):
    _sizes(c, f"network.{key}")
  _float(c, "network.init_std", low=0.0, low_open=True, what="a number > 0")
  _choice(c, "network.compute_dtype", COMPUTE_DTYPES)
  _int(c, "network.matmul_align", low=1)
  _int(c, "rollout_unroll", low=1)

  p = "ppo."
  _float(c, p + "learning_rate", low=0.0, low_open=True, what="a number > 0")
  _choice(c, p + "lr_schedule", LR_SCHEDULES)
  _float(c, p + "desired_kl", low=0.0, low_open=True, what="a number > 0")
  _float(c, p + "lr_factor", low=1.0, low_open=True, what="a number > 1")
  _float(c, p + "lr_min", low=0.0, low_open=True, what="a number > 0")
  _float(c, p + "lr_max", low=0.0, low_open=True, what="a number > 0")
  if c.ppo.lr_min > c.ppo.lr_max:
    _fail("ppo.lr_min", c.ppo.lr_min, f"a number <= ppo.lr_max ({c.ppo.lr_max})")
  _int(c, p + "num_epochs", low=1)
  _int(c, p + "num_minibatches", low=1)
  _float(c, p + "gamma", low=0.0, high=1.0)
  _float(c, p + "gae_lambda", low=0.0, high=1.0)
  _float(c, p + "clip_eps", low=0.0, low_open=True, what="a number > 0")
  _float(c, p + "value_clip", what="a number (<= 0 turns value clipping off)")
  _float(c, p + "value_coef", low=0.0, what="a number >= 0")
  _float(c, p + "entropy_coef", low=0.0, what="a number >= 0")
  _float(c, p + "max_grad_norm", low=0.0, low_open=True, what="a number > 0")
  for key in ("normalize_advantages", "normalize_rewards", "bootstrap_timeouts"):
    _bool(c, p + key)
  _choice(c, p + "shuffle", SHUFFLES)
  batch = c.num_envs * c.num_steps
  if batch % c.ppo.num_minibatches:
    _fail("ppo.num_minibatches", c.ppo.num_minibatches,
          f"a divisor of num_envs * num_steps = {batch}")

  s = "srl."
  _choice(c, s + "method", SRL_METHODS)
  if c.srl.coef is not None:  # None: the method's paper value (with_method_defaults)
    _float(c, s + "coef", low=0.0, what="a number >= 0 (lambda)")
  _int(c, s + "interval", low=1, what="an integer >= 1 (PPO iterations)")
  _float(c, s + "data_proportion", low=0.0, high=1.0, low_open=True)
  _choice(c, s + "target_encoder", TARGET_ENCODERS)
  _float(c, s + "augment.mask_prob", low=0.0, high=1.0)
  _float(c, s + "augment.noise_std", low=0.0, what="a number >= 0")
  _float(c, s + "augment.scale_low", low=0.0, what="a number >= 0")
  _float(c, s + "augment.scale_high", low=0.0, what="a number >= 0")
  if c.srl.augment.scale_low > c.srl.augment.scale_high:
    _fail("srl.augment.scale_low", c.srl.augment.scale_low,
          f"a number <= srl.augment.scale_high ({c.srl.augment.scale_high})")
  terms = _get(c, s + "pvp.privileged_terms")
  if (not isinstance(terms, (tuple, list)) or not terms
      or not all(isinstance(t, str) for t in terms)):
    _fail("srl.pvp.privileged_terms", terms,
          "a non-empty tuple of observation term names of privileged_state")
  _bool(c, s + "pvp.next_step_privileged")
  _int(c, s + "pvp.predictor_hidden", low=1)
  _float(c, s + "pvp.loss_scale", low=0.0, low_open=True, what="a number > 0")
  augs = _get(c, s + "simsiam.augmentations")
  if (not isinstance(augs, (tuple, list)) or len(augs) != 2
      or not all(a in AUGMENTATIONS for a in augs)):
    _fail("srl.simsiam.augmentations", augs,
          f"a pair of augmentation names from {list(AUGMENTATIONS)}")
  _int(c, s + "simsiam.predictor_hidden", low=1)
  _float(c, s + "simsiam.loss_scale", low=0.0, low_open=True, what="a number > 0")
  _int(c, s + "spr.horizon", low=1, what="an integer >= 1 (K prediction steps)")
  if c.srl.method == "spr" and c.srl.spr.horizon >= c.num_steps:
    _fail("srl.spr.horizon", c.srl.spr.horizon,
          f"an integer < num_steps ({c.num_steps}): windows of K+1 steps come from one rollout")
  _float(c, s + "spr.tau", low=0.0, high=1.0)
  _choice(c, s + "spr.augmentation", AUGMENTATIONS)
  _int(c, s + "spr.transition_hidden", low=1)
  _int(c, s + "spr.projector_dim", low=1)
  _bool(c, s + "spr.average_over_horizon")
  _int(c, s + "vae.latent_dim", low=1)
  _sizes(c, s + "vae.decoder_hidden")
  _float(c, s + "vae.beta", low=0.0, what="a number >= 0")
  if (c.srl.method == "pvp" and c.srl.target_encoder == "value" and c.symmetric_critic):
    _fail("srl.target_encoder", "value",
          "'policy' when symmetric_critic is True (a proprio-only critic has no "
          "privileged part for PvP's full view)")

  _int(c, "tsd.teacher_iterations", low=0)
  _float(c, "tsd.student_lr", low=0.0, low_open=True, what="a number > 0")
  _int(c, "tsd.num_epochs", low=1)
  _int(c, "tsd.num_minibatches", low=1)
  _float(c, "tsd.max_grad_norm", low=0.0, low_open=True, what="a number > 0")
  if c.algorithm == "tsd":
    if c.srl.method != "none":
      _fail("srl.method", c.srl.method, "'none' when algorithm is 'tsd'")
    if c.symmetric_critic:
      _fail("symmetric_critic", True, "False when algorithm is 'tsd'")
    if batch % c.tsd.num_minibatches:
      _fail("tsd.num_minibatches", c.tsd.num_minibatches,
            f"a divisor of num_envs * num_steps = {batch}")

  if "log" in c:
    _int(c, "log.every", low=1, what="an integer >= 1 (iterations per host call)")
    _bool(c, "log.tensorboard")
    _bool(c, "log.wandb")
    _choice(c, "log.wandb_mode", WANDB_MODES)
    _int(c, "checkpoint.every", low=1)
    if c.checkpoint.every % c.log.every:
      _fail("checkpoint.every", c.checkpoint.every,
            f"a multiple of log.every ({c.log.every}): checkpoints are written between "
            "host calls")
    _int(c, "checkpoint.keep", low=1)
    _bool(c, "checkpoint.env_state")
    _bool(c, "smoke")
    _bool(c, "cpu_fallback")
  if "distributed" in c:
    validate_distributed(c)
  return config


def with_method_defaults(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
  """A copy with the choices that depend on srl.method filled in: srl.method='tsd' ->
  algorithm 'tsd' without SRL; an unset srl.coef -> the method's paper lambda."""
  c = copy.deepcopy(config)
  if c.srl.method == "tsd":
    c.algorithm, c.srl.method = "tsd", "none"
  if c.srl.method not in SRL_METHODS:
    _fail("srl.method", c.srl.method, f"one of {list(CLI_METHODS)}")
  if c.srl.coef is None:
    c.srl.coef = DEFAULT_SRL_COEF[c.srl.method]
  return c


def is_inert(config: ml_collections.ConfigDict, key: str) -> bool:
  """Whether `key` changes nothing in what `config` trains: the SRL settings of a run
  without an SRL loss, another method's section, an augmentation setting that none of
  the method's augmentations reads, the TSD settings of a PPO run. A sweep point that
  differs from another only in such keys is the same run, trained once."""
  if key.startswith("srl.") and key != "srl.method":
    method = config.srl.method
    if method == "none":
      return True
    section, _, name = key[len("srl."):].partition(".")
    if section == "augment":
      used = {"simsiam": tuple(config.srl.simsiam.augmentations),
              "spr": (config.srl.spr.augmentation,)}.get(method, ())
      return all(name not in AUGMENT_KEYS[a] for a in used)
    return section in SRL_METHODS and section != method
  return key.startswith("tsd.") and config.algorithm != "tsd"


# How a run is launched, logged and checkpointed: not what it trains.
RUN_KEEPING_SECTIONS = ("checkpoint", "log", "distributed")
# Keys in which runs of more seeds of one point differ from its first run.
SEED_KEYS = ("num_seeds", "seed_offset")


def flat_dict(tree: dict, prefix: str = "") -> dict[str, Any]:
  """A nested dict (a config's JSON) as {dotted key: value}."""
  out = {}
  for key, value in tree.items():
    if isinstance(value, dict):
      out.update(flat_dict(value, f"{prefix}{key}."))
    else:
      out[f"{prefix}{key}"] = value
  return out


def is_bookkeeping(key: str) -> bool:
  """Whether a dotted config key says how long a run goes (nothing in training depends on
  the iteration count) or how it is launched, logged and checkpointed: not what it
  trains."""
  return key == "num_iterations" or key.split(".")[0] in RUN_KEEPING_SECTIONS


def run_differences(saved: ml_collections.ConfigDict, config: ml_collections.ConfigDict
                    ) -> dict[str, tuple[Any, Any]]:
  """{key: (saved's value, config's)} for each key in which a run of the config `saved`
  trains otherwise than `config`: every key but the bookkeeping ones, the keys `is_inert`
  for `config`, and the keys one of them lacks (added since the older run, which then
  trained what their defaults train). Both as resolved for the same machine
  (physics.impl 'auto' resolved)."""
  a = flat_dict(json.loads(saved.to_json_best_effort()))
  b = flat_dict(json.loads(config.to_json_best_effort()))
  return {key: (a[key], b[key]) for key in sorted(a.keys() & b.keys())
          if not is_bookkeeping(key) and not is_inert(config, key) and a[key] != b[key]}


def trains_the_same(saved: ml_collections.ConfigDict, config: ml_collections.ConfigDict
                    ) -> bool:
  """Whether a run of the config `saved` trained what `config` trains (`run_differences`),
  for at least `config.num_iterations` iterations."""
  return (saved.num_iterations >= config.num_iterations
          and not run_differences(saved, config))


def with_physics_impl(config: ml_collections.ConfigDict,
                      impl: str | None) -> ml_collections.ConfigDict:
  """`config` with env.overrides.physics.impl 'auto' replaced by `impl`, the backend it
  resolves to (None: `config` as it is), so that config.json says what ran and --resume
  continues on the same physics ('auto' depends on the machine and the device count)."""
  physics = config.env.overrides.get("physics")
  if impl is None or physics is None or physics.get("impl") != "auto":
    return config
  config = copy.deepcopy(config)
  with config.unlocked():
    config.env.overrides.physics.impl = impl
  return config


def overrides_name(overrides: dict[str, Any]) -> str:
  """A folder name for a set of config overrides, `key=value__key=value` (a sweep point's
  workdir); "base" for none."""
  if not overrides:
    return "base"
  return OVERRIDES_SEPARATOR.join(f"{k}={v}" for k, v in overrides.items()).replace("/", "-")


def overridden_keys(name: str) -> set[str]:
  """The config keys that `overrides_name` wrote into `name`."""
  return {part.partition("=")[0] for part in name.split(OVERRIDES_SEPARATOR)}


def _tiny_networks(c: ml_collections.ConfigDict) -> None:
  """Tiny networks and SRL heads, a one-iteration TSD teacher phase."""
  c.network.policy_encoder = c.network.value_encoder = (32, 16)
  c.network.policy_head = c.network.value_head = (16,)
  c.srl.pvp.predictor_hidden = c.srl.simsiam.predictor_hidden = 32
  c.srl.spr.transition_hidden, c.srl.spr.projector_dim, c.srl.spr.horizon = 32, 16, 3
  c.srl.vae.latent_dim, c.srl.vae.decoder_hidden = 8, (16,)
  c.tsd.teacher_iterations = 1


def shrink_to_smoke(c: ml_collections.ConfigDict) -> None:
  """Seconds-long CPU run of any experiment: few envs, steps and iterations, tiny
  networks; every code path (rollout, GAE, update, SRL, logging, checkpoints) still runs."""
  c.num_envs, c.num_steps, c.num_iterations = 4, 8, 2
  _tiny_networks(c)
  c.ppo.num_minibatches = 2
  if "log" in c:
    c.log.every = c.checkpoint.every = 1


def resolve(config: ml_collections.ConfigDict, backend: str | None = None
            ) -> ml_collections.ConfigDict:
  """What a run actually uses: method defaults, `smoke` shrinking and, on a machine
  without a GPU, the reduced default run (with a one-line notice); validated."""
  c = validate(with_method_defaults(config))  # the user's values, before any shrinking
  if c.smoke:
    shrink_to_smoke(c)
  elif c.cpu_fallback:
    if backend is None:
      import jax  # noqa: PLC0415
      backend = jax.default_backend()
    if backend == "cpu" and (c.num_envs > CPU_FALLBACK_NUM_ENVS
                             or c.num_iterations > CPU_FALLBACK_NUM_ITERATIONS):
      c.num_envs = min(c.num_envs, CPU_FALLBACK_NUM_ENVS)
      c.num_iterations = min(c.num_iterations, CPU_FALLBACK_NUM_ITERATIONS)
      if c.checkpoint.every > c.num_iterations:  # still one checkpoint at the end
        c.checkpoint.every = max(c.log.every, c.num_iterations - c.num_iterations % c.log.every)
      print(f"[pvp_jax] no GPU: reduced run ({c.num_envs} envs, {c.num_iterations} "
            "iterations); set --config.cpu_fallback=False to run the full config on CPU")
  return validate(c)


def _tuples(value: Any) -> Any:
  if isinstance(value, dict):
    return {k: _tuples(v) for k, v in value.items()}
  if isinstance(value, list):
    return tuple(_tuples(v) for v in value)
  return value


def _merge(base: dict, stored: dict) -> dict:
  out = dict(base)
  for key, value in stored.items():
    out[key] = (_merge(base[key], value) if isinstance(value, dict)
                and isinstance(base.get(key), dict) else value)
  return out


# What a key meant in files written before it existed, where the default has changed
# since: those runs trained with this value.
_VALUES_BEFORE_KEY = {"network": {"compute_dtype": "float32"}}


def from_json(text: str) -> ml_collections.ConfigDict:
  """The ConfigDict a run saved as config.json or in a policy file (lists back to
  tuples); keys added to pvp_jax after it was written take their defaults (or the value
  they had before the key existed), so older runs resume and older policies load as they
  trained."""
  defaults = json.loads(default_config().to_json_best_effort())
  defaults = _merge(defaults, _VALUES_BEFORE_KEY)
  return ml_collections.ConfigDict(_tuples(_merge(defaults, json.loads(text))))


def tiny_config(method: str = "none", num_envs: int = 8, num_steps: int = 8,
                num_seeds: int = 1) -> ml_collections.ConfigDict:
  """Tiny networks and batches for tests and smoke runs (pointmass task by default)."""
  c = default_config()
  c.num_envs, c.num_steps, c.num_seeds = num_envs, num_steps, num_seeds
  _tiny_networks(c)
  if method == "tsd":
    c.algorithm = "tsd"
  elif method == "symmetric":
    c.symmetric_critic = True
  else:
    c.srl.method = method
  return c
