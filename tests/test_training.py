"""The jitted training loop: every method runs, PPO and PPO+PvP learn the pointmass
task, seeds are independent, resume is exact, NaN updates are skipped, time-outs keep
their final observation, 2 devices == 1 device, the loop runs on MuJoCo Warp's physics,
and config errors name the key."""

import os
import pathlib
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from pvp_jax.config import ConfigError, default_config, tiny_config, validate
from pvp_jax.training import make_trainer, wrap_env

METHODS = ("none", "pvp", "simsiam", "spr", "vae", "tsd", "symmetric")
REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]


def _leaves_equal(a, b):
  return all(np.array_equal(x, y, equal_nan=True)
             for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


@pytest.fixture(scope="module")
def two_iterations():
  """Each method: (trainer, initial state, state after 2 iterations, metrics)."""
  out = {}
  for method in METHODS:
    cfg = tiny_config(method, num_envs=4, num_steps=4)
    cfg.normalize_observations = method in ("pvp", "tsd")
    trainer = make_trainer(cfg)
    s0 = trainer.init()
    s2, metrics = trainer.run(s0, 2)
    out[method] = (trainer, s0, s2, jax.device_get(metrics))
  return out


@pytest.mark.parametrize("method", METHODS)
def test_every_method_runs_two_iterations(two_iterations, method):
  trainer, s0, s2, metrics = two_iterations[method]
  for key in ("episode/return", "ppo/lr", "learner/nonfinite_skips", "env/reward/tracking",
              "env/kpi/vel_error", "srl/active", "iteration"):
    assert metrics[key].shape == (1, 2), key
  np.testing.assert_array_equal(metrics["iteration"][0], [0, 1])
  assert int(s2.iteration) == 2
  assert np.all(metrics["learner/nonfinite_skips"] == 0)
  for key, value in metrics.items():
    if not key.startswith("episode/"):
      assert np.all(np.isfinite(value)), key
  if method == "tsd":
    np.testing.assert_array_equal(metrics["tsd/phase"][0], [0, 1])
    assert metrics["tsd/distill_loss"][0, 1] > 0
    assert not _leaves_equal(s0.learner.student, s2.learner.student)
  else:
    assert not _leaves_equal(s0.learner.params, s2.learner.params)
  if method in ("pvp", "simsiam", "spr", "vae"):
    np.testing.assert_array_equal(metrics["srl/active"][0], [1, 1])
    assert np.all(metrics["srl/loss"][0] != 0)
    assert not _leaves_equal(s0.learner.srl.params, s2.learner.srl.params)
  if method == "symmetric":
    assert trainer.net.critic_dim == trainer.proprio_dim
  action = trainer.policy_fn(trainer.deploy_params(s2))(jnp.zeros(trainer.proprio_dim))
  assert action.shape == (trainer.env.action_size,)


def test_resume_is_exact(two_iterations):
  trainer, s0, s2, metrics = two_iterations["none"]
  s1, m1 = trainer.run(s0, 1)
  s2b, m2 = trainer.run(s1, 1)
  assert _leaves_equal(s2.learner, s2b.learner)
  assert _leaves_equal(s2.env_state, s2b.env_state)
  np.testing.assert_array_equal(metrics["ppo/policy_loss"][0], [m1["ppo/policy_loss"][0, 0],
                                                                m2["ppo/policy_loss"][0, 0]])


def test_speed_options_keep_the_numbers(two_iterations):
  """Donating the state, unrolling the rollout scan and zero-padding the matmuls'
  contracting dimension change speed, not results; the default bfloat16 matmuls differ
  from float32 by bf16 rounding only."""
  trainer, s0, s2, metrics = two_iterations["none"]
  copy = jax.tree.map(jnp.copy, s0)
  s2_donated, m_donated = trainer.run(copy, 2, donate=True)
  assert _leaves_equal(s2.learner, s2_donated.learner)
  np.testing.assert_array_equal(metrics["ppo/policy_loss"], m_donated["ppo/policy_loss"])
  cfg = trainer.config.copy_and_resolve_references()
  cfg.rollout_unroll = 2
  unrolled = make_trainer(cfg)
  s2_unrolled, _ = unrolled.run(unrolled.init(), 2)
  for a, b in zip(jax.tree.leaves(s2_unrolled.learner.params), jax.tree.leaves(s2.learner.params)):
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
  assert trainer.config.network.matmul_align == 8 and trainer.net.actor_dim % 8
  cfg.rollout_unroll, cfg.network.matmul_align = 1, 1
  plain = make_trainer(cfg)   # unpadded matmuls: the same parameters and numbers
  s2_plain, _ = plain.run(plain.init(), 2)
  for a, b in zip(jax.tree.leaves(s2_plain.learner.params), jax.tree.leaves(s2.learner.params)):
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
  assert cfg.network.compute_dtype == "bfloat16"  # the default
  cfg.network.compute_dtype = "float32"
  f32 = make_trainer(cfg)
  obs = jax.random.normal(jax.random.PRNGKey(3), (64, trainer.net.actor_dim))
  params = jax.tree.map(lambda x: x[0], s0.learner.params)
  exact = f32.net.policy_mean(params, obs)
  approx = trainer.net.policy_mean(params, obs)
  assert approx.dtype == jnp.float32
  assert 0 < float(jnp.abs(approx - exact).max()) < 0.05 * float(jnp.abs(exact).max()) + 0.02


def test_nonfinite_update_is_skipped_and_counted(two_iterations):
  trainer, s0, _, _ = two_iterations["none"]
  head = s0.learner.params["policy_head"]["params"]["dense_1"]
  bad_params = jax.tree.map(lambda x: x, s0.learner.params)
  bad_params["policy_head"]["params"]["dense_1"] = dict(head, bias=head["bias"] * jnp.nan)
  bad = s0.replace(learner=s0.learner.replace(params=bad_params))
  s1, m = trainer.run(bad, 1)
  cfg = trainer.config.ppo
  assert float(m["learner/nonfinite_skips"][0, 0]) == cfg.num_epochs * cfg.num_minibatches
  assert _leaves_equal(s1.learner.params, bad_params)
  assert _leaves_equal(s1.learner.opt_state, s0.learner.opt_state)
  np.testing.assert_array_equal(s1.learner.lr, s0.learner.lr)
  assert np.all(np.isfinite(jax.tree.leaves(s1.env_state.obs)[0]))  # env guards actions


@pytest.mark.parametrize("method", ["pvp", "tsd"])  # the PPO, SRL and student Adams
def test_the_update_builds_no_optimizer(two_iterations, method, monkeypatch):
  """The trainer's optimisers are built once; a traced train step makes none."""
  from pvp_jax import ppo
  trainer, s0, _, _ = two_iterations[method]
  built = []
  monkeypatch.setattr(ppo, "make_optimizer", lambda *a, **k: built.append(a))
  jax.eval_shape(trainer.train_step, s0)
  assert built == []


def test_timeout_keeps_the_final_observation():
  env = envs.make("PointMass-Velocity")
  wrapped = wrap_env(env, episode_length=3, num_envs_total=2)
  keys = jax.random.split(jax.random.PRNGKey(0), 2)
  state = wrapped.reset(keys)
  raw = env.reset(keys[0])
  step = jax.jit(wrapped.step)
  for _ in range(3):
    state = step(state, jnp.full((2, 2), 0.3))
    raw = env.step(raw, jnp.full((2,), 0.3))
  np.testing.assert_array_equal(state.done, [1.0, 1.0])
  np.testing.assert_array_equal(state.info["truncation"], [1.0, 1.0])
  np.testing.assert_allclose(state.info["final_obs"]["state"][0], raw.obs["state"], rtol=1e-6)
  first = wrapped.reset(keys)
  np.testing.assert_allclose(state.obs["state"], first.obs["state"])  # auto-reset obs


def test_ppo_and_pvp_learn_pointmass_with_two_seeds():
  """Random policy: return ~32 of ~100 per episode; both methods pass 55 in 60 iterations,
  and the two vmapped seeds follow different curves."""
  for method in ("none", "pvp"):
    cfg = tiny_config(method, num_envs=64, num_steps=32, num_seeds=2)
    cfg.network.policy_encoder = cfg.network.value_encoder = (64, 64, 32)
    cfg.network.policy_head = cfg.network.value_head = (32,)
    cfg.srl.pvp.predictor_hidden = 64
    trainer = make_trainer(cfg)
    state = trainer.init()
    state, metrics = trainer.run(state, 60)
    returns = np.asarray(metrics["episode/return"])
    assert returns.shape == (2, 60)
    final = np.nanmean(returns[:, -10:], axis=1)
    start = np.nanmean(returns[:, :8], axis=1)  # first episodes end in iteration 3
    assert np.all(final > 55.0), (method, final)
    assert np.all(final > start + 15.0), (method, start, final)
    assert not np.allclose(returns[0], returns[1], equal_nan=True)


def test_a_run_of_later_seeds_trains_what_a_larger_run_trains_for_them():
  """seed_offset=2 with one seed trains seed 2 of a three-seed run: its env draws, its
  initial parameters and its updates (so a point can be given more seeds later)."""
  cfg = tiny_config("pvp", num_envs=4, num_steps=4, num_seeds=3)
  # bf16 rounds a batch of 3 seeds' matmuls otherwise than one seed's: equal draws, then
  # updates that agree to bf16's precision only; float32 shows the rest is the same
  cfg.network.compute_dtype = "float32"
  trainer = make_trainer(cfg)
  _, three = trainer.run(trainer.init(), 2)
  cfg.num_seeds, cfg.seed_offset = 1, 2
  trainer = make_trainer(cfg)
  _, one = trainer.run(trainer.init(), 2)
  for key in ("episode/return", "ppo/policy_loss", "srl/loss", "env/kpi/vel_error"):
    np.testing.assert_allclose(one[key][0], three[key][2], rtol=1e-5, atol=1e-6,
                               err_msg=key)
  assert not np.allclose(three["ppo/policy_loss"][1], three["ppo/policy_loss"][2])
  # domain randomisation: env i draws the same model in any batch that holds it
  from pvp_jax.training.env_wrappers import randomization_keys
  np.testing.assert_array_equal(randomization_keys(0, 8, 4), randomization_keys(0, 0, 12)[8:])


DATA_PARALLEL_SCRIPT = textwrap.dedent("""
    import dataclasses, os, re, sys, tempfile
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    os.environ["JAX_PLATFORMS"] = "cpu"
    import jax, numpy as np
    # the compiled programs' text is read from the persistent cache, not compiled again
    jax.config.update("jax_compilation_cache_dir", tempfile.mkdtemp())
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    from pvp_jax.config import ConfigError, tiny_config
    from pvp_jax.training import make_trainer
    assert len(jax.devices()) == 2, jax.devices()
    method = sys.argv[1]

    def config(num_devices, shuffle="global", num_seeds=2):
      cfg = tiny_config(method, num_envs=8, num_steps=8, num_seeds=num_seeds)
      cfg.normalize_observations = True
      cfg.ppo.lr_schedule = "fixed"  # the adaptive rule's thresholds could amplify ulps
      # bf16 rounds each device's weight gradients before their sum, so 1 and 2 devices
      # would agree to bf16's precision only; the split itself is checked in float32
      cfg.network.compute_dtype = "float32"
      cfg.num_devices, cfg.ppo.shuffle = num_devices, shuffle
      return cfg

    def train(trainer, count_gathers=False):
      state, metrics = trainer.run(trainer.init(), 2)
      devices = state.env_state.obs["state"].sharding.device_set
      assert len(devices) == len(trainer.mesh.devices.flat), devices
      gathers = None
      if count_gathers:   # all-gathers in the compiled program
        text = trainer._run_cache[(2, False)].lower(trainer.init()).compile().as_text()
        gathers = len(re.findall(r"all-gather(?:-start)?\\(", text))
      return jax.device_get((state.learner, metrics)), gathers

    def assert_close(a, b):
      (l1, m1), (l2, m2) = a, b
      for x, y in zip(jax.tree.leaves(l1), jax.tree.leaves(l2)):
        np.testing.assert_allclose(x, y, rtol=2e-3, atol=2e-5)
      for key in m1:
        np.testing.assert_allclose(m1[key], m2[key], rtol=2e-3, atol=2e-5, err_msg=key)

    one, _ = train(make_trainer(config(1)))
    two, _ = train(make_trainer(config(2)))
    assert_close(one, two)
    print("DATA_PARALLEL_OK")
    if method != "pvp":
      sys.exit(0)
    # Device-local minibatches (ppo.shuffle='device'): one device drawing the same
    # per-device minibatches computes the same numbers, so only the draw changes; the
    # compiled update gathers less between the devices. One seed: with as many seeds as
    # devices XLA also splits the seed axis of the parameters, which adds gathers to both.
    two, gathers_global = train(make_trainer(config(2, "global", num_seeds=1)), True)
    local = make_trainer(config(2, "device", num_seeds=1))
    assert local.shuffle_blocks == 2
    two_local, gathers_local = train(local, True)
    one_local, _ = train(dataclasses.replace(make_trainer(config(1, "device", num_seeds=1)),
                                             shuffle_blocks=2, _run_cache={}))
    assert_close(one_local, two_local)
    assert not np.allclose(two[0].params["log_std"], two_local[0].params["log_std"],
                           rtol=1e-6, atol=0)
    np.testing.assert_array_equal(two[1]["reward/raw_mean"][:, 0],
                                  two_local[1]["reward/raw_mean"][:, 0])   # same 1st rollout
    assert gathers_local < gathers_global, (gathers_local, gathers_global)
    for key, value, message in (("num_envs", 5, "'num_envs' got 5; allowed: a multiple of"),
                                ("ppo.num_minibatches", 64, "'ppo.num_minibatches' got 64")):
      cfg = config(2, "device", num_seeds=1)
      (cfg.ppo if key.startswith("ppo.") else cfg)[key.split(".")[-1]] = value
      try:
        make_trainer(cfg)
        raise AssertionError(key)
      except ConfigError as e:
        assert message in str(e), e
    print("DEVICE_SHUFFLE_OK", gathers_local, gathers_global)
""")


@pytest.mark.parametrize("method", ["pvp", "spr"])  # SPR: random draws in the SRL loss
def test_two_devices_match_one_device(method):
  """2 fake CPU devices compute what 1 does; for PvP also with ppo.shuffle='device',
  which changes only which samples a minibatch holds (a device draws its share from its
  own envs) and compiles to fewer gathers between the devices."""
  env = dict(os.environ)
  env["PYTHONPATH"] = str(REPO_ROOT) + os.pathsep + env.get("PYTHONPATH", "")
  result = subprocess.run([sys.executable, "-c", DATA_PARALLEL_SCRIPT, method], cwd=REPO_ROOT,
                          env=env, capture_output=True, text=True, timeout=900)
  assert "DATA_PARALLEL_OK" in result.stdout, result.stdout[-3000:] + result.stderr[-3000:]
  if method == "pvp":
    assert "DEVICE_SHUFFLE_OK" in result.stdout, result.stdout[-3000:] + result.stderr[-3000:]


@pytest.mark.parametrize("key,value,pattern", [
    ("srl.method", "byol", r"'srl.method' got 'byol'.*'pvp'"),
    ("srl.data_proportion", 0.0, r"'srl.data_proportion' got 0.0.*\(0.0, 1.0\]"),
    ("srl.data_proportion", 1.5, r"'srl.data_proportion' got 1.5"),
    ("srl.interval", 0, r"'srl.interval' got 0.*>= 1"),
    ("srl.target_encoder", "critic", r"'srl.target_encoder' got 'critic'"),
    ("ppo.num_minibatches", 3, r"'ppo.num_minibatches' got 3.*divisor"),
    ("network.policy_encoder", (), r"'network.policy_encoder'"),
    ("algorithm", "sac", r"'algorithm' got 'sac'"),
    ("srl.simsiam.augmentations", ("random_masking", "blur"), r"augmentations"),
    ("network.compute_dtype", "float16", r"'network.compute_dtype' got 'float16'.*bfloat16"),
    ("rollout_unroll", 0, r"'rollout_unroll' got 0"),
    ("network.matmul_align", 0, r"'network.matmul_align' got 0.*>= 1"),
    ("seed_offset", -1, r"'seed_offset' got -1.*>= 0"),
])
def test_validate_names_key_value_and_allowed(key, value, pattern):
  cfg = default_config()
  node = cfg
  *parents, leaf = key.split(".")
  for part in parents:
    node = node[part]
  node[leaf] = value
  with pytest.raises(ConfigError, match=pattern):
    validate(cfg)


class _EnvWithoutEpisodeLength:
  observation_size = {"state": 2, "privileged_state": 3}


@pytest.mark.parametrize("key,value,pattern", [
    ("env.name", "PointMass-Speed", r"'env.name' got 'PointMass-Speed'; allowed: one of .*"
     r"'PointMass-Velocity'"),
    ("num_devices", 2, r"'num_devices' got 2; allowed: -1 or 1..1"),
    ("srl.pvp.privileged_terms", ("no_such_term",),
     r"'srl.pvp.privileged_terms' got \('no_such_term',\).*available terms"),
])
def test_make_trainer_errors_are_config_errors(key, value, pattern):
  """What only the built env and the devices can tell is a ConfigError too (the CLIs
  print it as one line)."""
  cfg = tiny_config("pvp")
  node = cfg
  for part in key.split(".")[:-1]:
    node = node[part]
  node[key.split(".")[-1]] = value
  with pytest.raises(ConfigError, match=pattern):
    make_trainer(cfg)


def test_an_env_without_its_own_episode_length_needs_the_key():
  with pytest.raises(ConfigError, match=r"'env.episode_length' got -1.*allowed: an integer"):
    make_trainer(tiny_config(), env=_EnvWithoutEpisodeLength())


def test_default_config_is_valid_and_has_paper_values():
  cfg = validate(default_config())
  assert (cfg.num_envs, cfg.num_steps, cfg.ppo.num_epochs, cfg.ppo.num_minibatches) == (
      4096, 32, 5, 4)
  assert (cfg.ppo.learning_rate, cfg.ppo.desired_kl, cfg.ppo.max_grad_norm) == (1e-3, 0.01, 0.5)
  with pytest.raises(ConfigError, match="'srl.target_encoder'"):
    bad = default_config()
    bad.srl.method, bad.srl.target_encoder, bad.symmetric_critic = "pvp", "value", True
    validate(bad)


OLI = "LimX-Oli-31dof-Velocity"


# The methods whose learner reads the humanoid's observation layout by name or by view
# (the proprio-only critic, the student's proprio input); PvP's privileged term by name
# reaches the learner in the Oli CLI smoke run (tests/test_cli.py) and the Oli export
# tests; the others take the same vectors, and their learners run on PointMass above
# and, for the SRL methods, build on the mimic task (tests/test_mimic.py).
LAYOUT_METHODS = ("tsd", "symmetric")


@pytest.mark.slow
@pytest.mark.parametrize("method", LAYOUT_METHODS)
def test_layout_methods_run_on_the_oli_velocity_env(method):
  """2 iterations of 2 envs x 4 steps on the MJX humanoid (about a minute each on CPU,
  mostly the MJX compile): observation layouts and domain randomisation reach the
  learner."""
  if OLI not in envs.registered():
    pytest.skip(f"{OLI} is not registered")
  cfg = tiny_config(method, num_envs=2, num_steps=4)
  cfg.env.name = OLI
  cfg.env.episode_length = 1000
  cfg.ppo.num_minibatches = cfg.tsd.num_minibatches = 2
  trainer = make_trainer(cfg)
  state, metrics = trainer.run(trainer.init(), 2)
  metrics = jax.device_get(metrics)
  assert int(state.iteration) == 2
  assert np.all(metrics["learner/nonfinite_skips"] == 0)
  for key in ("ppo/lr", "env/kpi/lin_vel_error", "reward/raw_mean"):
    assert np.all(np.isfinite(metrics[key])), key
  action = trainer.policy_fn(trainer.deploy_params(state))(jnp.zeros(trainer.proprio_dim))
  assert action.shape == (31,)


@pytest.mark.slow
@pytest.mark.warp
def test_pvp_runs_on_mujoco_warp():
  """The whole loop (rollout scan, GAE, PPO + PvP update, donated state) on MuJoCo Warp's
  physics: the trainer sizes Warp's one contact pool for its batch of envs, and no
  contact is dropped."""
  cfg = tiny_config("pvp", num_envs=2, num_steps=4)
  cfg.env.name = "Unitree-G1-29dof-Velocity"
  cfg.env.episode_length = 1000
  cfg.env.overrides.physics = dict(impl="warp")
  trainer = make_trainer(cfg)
  state, metrics = trainer.run(trainer.init(), 2, donate=True)  # as the CLI runs it
  metrics = jax.device_get(metrics)
  assert int(state.iteration) == 2
  np.testing.assert_array_equal(metrics["env/physics/buffer_overflow"], 0)
  assert np.all(metrics["learner/nonfinite_skips"] == 0)
  for key in ("srl/loss", "env/kpi/lin_vel_error", "reward/raw_mean"):
    assert np.all(np.isfinite(metrics[key])), key


def test_aligned_matmuls_pad_inside_the_program_only(two_iterations):
  """The padding is in the traced program (so the GPU gets aligned GEMM operands), the
  kernel parameter keeps the input's size (checkpoints and policy files are unchanged)."""
  trainer, s0, _, _ = two_iterations["none"]
  params = jax.tree.map(lambda x: x[0], s0.learner.params)
  dim = trainer.net.actor_dim
  assert params["policy_encoder"]["params"]["dense_0"]["kernel"].shape[0] == dim
  obs = jnp.zeros((5, dim))
  text = jax.jit(trainer.net.policy_mean).lower(params, obs).as_text()
  dtype = {"float32": "f32", "bfloat16": "bf16"}[trainer.config.network.compute_dtype]
  assert f"tensor<5x{dim + (-dim % 8)}x{dtype}>" in text  # padded in the compute dtype
