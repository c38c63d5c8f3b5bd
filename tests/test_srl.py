"""SRL methods: stop-gradient, PvP's zero slot, the interval gate, the data proportion,
SPR windows, VAE's KL, augmentations."""

import dataclasses
import re
import types

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from pvp_jax import ppo, training
from pvp_jax.config import SRL_METHODS, ConfigError, tiny_config
from pvp_jax.networks import MLP, ActorCritic
from pvp_jax.srl import SlotView, SRLDims, make_method
from pvp_jax.srl import augmentations as aug
from pvp_jax.srl.simsiam import SiamesePredictor, negative_cosine
from pvp_jax.srl.spr import OnlinePredictor, Projector, project_predict, window_valid
from pvp_jax.srl.vae import gaussian_kl_to_standard
from pvp_jax.training import SRL_ROW_ALIGN, Trainer, make_trainer, shared_input_keys

ENCODER = MLP((16, 8))


def _encode(params, x):
  return ENCODER.apply(params, x)


@pytest.fixture(scope="module")
def pvp_setup():
  cfg = tiny_config("pvp")
  cfg.srl.pvp.predictor_hidden = 16
  method = make_method(cfg.srl)
  k = jax.random.split(jax.random.PRNGKey(0), 5)
  enc_params = ENCODER.init(k[0], jnp.zeros((1, 6)))
  state = method.init(k[1], SRLDims(6, 8, 2), enc_params)
  full = jax.random.normal(k[2], (64, 6))
  batch = {"view_full": full, "view_masked": full.at[:, 4:].set(0.0)}
  return method, enc_params, state, batch


def test_make_method_builds_every_configurable_method():
  """config.SRL_METHODS, which validation checks srl.method against, is the list of
  what make_method builds."""
  cfg = tiny_config()
  for name in SRL_METHODS:
    cfg.srl.method = name
    method = make_method(cfg.srl)
    assert (method is None) if name == "none" else (method.name == name)
  cfg.srl.method = "byol"
  with pytest.raises(ConfigError, match=re.escape(f"got 'byol'; allowed: one of "
                                                  f"{list(SRL_METHODS)}")):
    make_method(cfg.srl)


def test_negative_cosine_stops_gradient():
  p, z = jnp.array([[1.0, 2.0]]), jnp.array([[0.5, -1.0]])
  assert np.all(np.asarray(jax.grad(lambda z: negative_cosine(p, z).sum())(z)) == 0.0)
  np.testing.assert_allclose(negative_cosine(p, 2 * p), -1.0, rtol=1e-6)


def test_siamese_predictor_normalises_each_view_on_its_own():
  """The views share one stacked call, but each keeps its own BatchNorm statistics, as
  with one call per view; the parameters are shared."""
  module = SiamesePredictor(16, 8)
  z1, z2 = jax.random.normal(jax.random.PRNGKey(0), (2, 32, 8))
  variables = module.init(jax.random.PRNGKey(1), jnp.stack([z1, z2]))
  shapes = sorted(x.shape for x in jax.tree.leaves(variables["params"]))
  assert shapes == sorted([(8, 16), (16,), (16,), (16, 8), (8,)])  # none per view

  def second_view(first):
    p, _ = module.apply(variables, jnp.stack([first, z2]), mutable=["batch_stats"])
    return p[1]
  np.testing.assert_allclose(second_view(z1), second_view(5.0 * z1 + 3.0), rtol=1e-5, atol=1e-6)


def test_pvp_gradient_skips_the_target_branch(pvp_setup):
  method, enc_params, state, batch = pvp_setup
  rng = jax.random.PRNGKey(1)
  grad = jax.grad(lambda e: method.loss(state.params, state.extra, _encode, e, batch,
                                        rng)[0])(enc_params)
  z_const = _encode(enc_params, batch["view_full"])
  zm_const = _encode(enc_params, batch["view_masked"])
  module = SiamesePredictor(16, 8)

  def cosine(a, b):
    a = a / jnp.linalg.norm(a, axis=-1, keepdims=True)
    b = b / jnp.linalg.norm(b, axis=-1, keepdims=True)
    return jnp.sum(a * b, axis=-1)

  def reference(e, detach):
    z, zm = _encode(e, batch["view_full"]), _encode(e, batch["view_masked"])
    (p, pm), _ = module.apply({"params": state.params, **state.extra}, jnp.stack([z, zm]),
                              mutable=["batch_stats"])
    tz, tzm = (z_const, zm_const) if detach else (z, zm)
    return 0.5 * jnp.mean(-cosine(p, tzm) - cosine(pm, tz))

  expected = jax.grad(lambda e: reference(e, True))(enc_params)
  through = jax.grad(lambda e: reference(e, False))(enc_params)
  for g, e, t in zip(jax.tree.leaves(grad), jax.tree.leaves(expected), jax.tree.leaves(through)):
    np.testing.assert_allclose(g, e, rtol=1e-4, atol=1e-6)
  assert max(float(jnp.abs(g - t).max()) for g, t in zip(
      jax.tree.leaves(grad), jax.tree.leaves(through))) > 1e-4


def test_pvp_loss_falls_when_trained_alone(pvp_setup):
  method, enc_params, state, batch = pvp_setup
  params = {"enc": enc_params, "srl": state.params}
  opt = optax.adam(3e-3)

  def loss_fn(p, extra):
    loss, (extra, _) = method.loss(p["srl"], extra, _encode, p["enc"], batch,
                                   jax.random.PRNGKey(0))
    return loss, extra

  @jax.jit
  def step(p, o, extra):
    (loss, extra), g = jax.value_and_grad(loss_fn, has_aux=True)(p, extra)
    u, o = opt.update(g, o, p)
    return optax.apply_updates(p, u), o, extra, loss

  opt_state, extra = opt.init(params), state.extra
  losses = []
  for _ in range(150):
    params, opt_state, extra, loss = step(params, opt_state, extra)
    losses.append(float(loss))
  assert losses[-1] < losses[0] - 0.3, (losses[0], losses[-1])
  assert losses[-1] >= -1.0 - 1e-4  # 0.5 * (2 negative cosines) is bounded by -1


# --- the interval gate, the data proportion and PvP's slot, in the trainer ----------

@pytest.fixture(scope="module")
def gated():
  cfg = tiny_config("pvp", num_envs=16, num_steps=8)
  cfg.srl.interval = 2
  cfg.srl.data_proportion = 0.5
  cfg.normalize_observations = True
  trainer = make_trainer(cfg)
  s0 = trainer.init()
  s1, m1 = trainer.run(s0, 1)   # iteration 0: on
  s2, m2 = trainer.run(s1, 1)   # iteration 1: off
  s3, m3 = trainer.run(s2, 1)   # iteration 2: on
  return trainer, (s0, s1, s2, s3), (m1, m2, m3)


def _same(a, b):
  return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def test_interval_gate_freezes_srl_state_when_off(gated):
  _, (s0, s1, s2, s3), (m1, m2, m3) = gated
  assert [float(m["srl/active"][0, 0]) for m in (m1, m2, m3)] == [1.0, 0.0, 1.0]
  assert not _same(s0.learner.srl.params, s1.learner.srl.params)
  assert _same(s1.learner.srl, s2.learner.srl)                    # params + BN stats
  assert _same(s1.learner.srl_opt_state, s2.learner.srl_opt_state)  # Adam moments + count
  assert not _same(s1.learner.params, s2.learner.params)          # PPO still learns
  assert not _same(s2.learner.srl.params, s3.learner.srl.params)
  assert float(m2["srl/loss"][0, 0]) == 0.0


def test_data_proportion_sets_the_srl_rows(gated):
  trainer = gated[0]
  assert trainer.srl_rows(32) == 16   # p = 0.5 of a minibatch of 32 (16 envs x 8 steps / 4)
  tiny = types.SimpleNamespace(config=tiny_config("pvp"))
  for p, rows in ((1.0, 32), (0.1, 3), (0.01, 1)):
    tiny.config.srl.data_proportion = p
    assert Trainer.srl_rows(tiny, 32) == rows
  # a minibatch of at least SRL_ROW_ALIGN rows: a multiple of it (GEMM tiles); p = 1 takes all
  for p, minibatch, rows in ((0.15, 32768, 4864), (0.25, 32768, 8192), (0.01, 32768, 384),
                             (0.001, 32768, 128),
                             (0.99, 1000, 1000), (1.0, 1000, 1000), (0.5, 200, 128)):
    tiny.config.srl.data_proportion = p
    assert Trainer.srl_rows(tiny, minibatch) == rows, (p, minibatch)
    assert rows == minibatch or rows % SRL_ROW_ALIGN == 0


def test_pvp_deployed_input_has_a_zero_slot(gated):
  trainer, (_, _, s2, _), _ = gated
  slot = len(trainer.pvp_indices)
  assert trainer.net.actor_dim == trainer.proprio_dim + slot
  obs = jax.tree.map(lambda x: x[:4], trainer._seed_view(s2.env_state.obs))
  learner = jax.tree.map(lambda x: x[0], s2.learner)
  nobs = trainer.normalize(learner.obs_norm, jax.tree.map(lambda x: x[0], obs))
  actor_in = trainer.actor_input(nobs)
  assert np.all(np.asarray(actor_in[:, -slot:]) == 0.0)
  params = trainer.deploy_params(s2)
  act = trainer.policy_fn(params)
  expected = trainer.net.policy_mean(learner.params, actor_in)
  np.testing.assert_allclose(act(obs["state"][0]), expected, rtol=1e-5, atol=1e-6)
  # The slot's input weights do not matter at deployment: the slot is zero.
  kernel = params["actor"]["policy_encoder"]["params"]["dense_0"]["kernel"]
  perturbed = jax.tree.map(lambda x: x, params)
  perturbed["actor"]["policy_encoder"]["params"]["dense_0"]["kernel"] = kernel.at[-slot:].add(5.0)
  np.testing.assert_allclose(trainer.policy_fn(perturbed)(obs["state"][0]), expected,
                             rtol=1e-5, atol=1e-6)


def test_pvp_privileged_terms_are_checked():
  cfg = tiny_config("pvp")
  cfg.srl.pvp.privileged_terms = ("no_such_term",)
  with pytest.raises(ValueError, match="srl.pvp.privileged_terms.*available terms"):
    make_trainer(cfg)


# --- SPR ---------------------------------------------------------------------------

def test_spr_windows_never_cross_dones():
  dones = jnp.array([0, 0, 1, 0, 0, 0], jnp.float32)[:, None]
  valid = window_valid(dones, horizon=2)
  np.testing.assert_array_equal(np.asarray(valid[:, 0]), [1, 0, 0, 1, 0, 0])


def test_spr_window_gather_follows_time_within_one_env():
  cfg = tiny_config("spr")
  method = make_method(cfg.srl)  # horizon 3
  num_steps, num_envs = 6, 2
  x = jnp.arange(num_steps * num_envs, dtype=jnp.float32).reshape(num_steps, num_envs, 1)
  dones = jnp.zeros((num_steps, num_envs)).at[3, 1].set(1.0)
  data = {"x": x, "action": x * 10, "done": dones, "valid": window_valid(dones, 3)}
  idx = jnp.array([0 * num_envs + 0, 1 * num_envs + 1, 2 * num_envs + 0])
  trainer = types.SimpleNamespace(method=method, encoder_key="policy_encoder")
  batch = Trainer._srl_batch(trainer, data, x.reshape(-1, 1)[idx], idx, num_envs)
  np.testing.assert_array_equal(batch["seq_x"][0, :, 0], x[0:4, 0, 0])
  np.testing.assert_array_equal(batch["seq_x"][1, :, 0], x[1:5, 1, 0])
  np.testing.assert_array_equal(batch["seq_action"][2, :, 0], x[2:5, 0, 0] * 10)
  np.testing.assert_array_equal(batch["seq_valid"], [True, False, True])


def test_spr_folded_projector_is_the_projector_then_the_predictor():
  """The fold changes the arithmetic, not the function or its gradients."""
  k = jax.random.split(jax.random.PRNGKey(0), 3)
  z = jax.random.normal(k[0], (4, 3, 8))
  params = {"projector": Projector(16).init(k[1], z),
            "predictor": OnlinePredictor(16).init(k[2], jnp.zeros((1, 16)))}
  params = jax.tree.map(lambda p: p + 0.1, params)   # non-zero biases

  def unfolded(p, z):
    return OnlinePredictor(16).apply(p["predictor"], Projector(16).apply(p["projector"], z))

  def folded(p, z):
    return project_predict(OnlinePredictor(16), p["projector"], p["predictor"], z)
  np.testing.assert_allclose(folded(params, z), unfolded(params, z), rtol=1e-5, atol=1e-6)
  objective = lambda f: lambda p, z: jnp.sum(jnp.sin(f(p, z)))  # noqa: E731
  grads = [jax.grad(objective(f), argnums=(0, 1))(params, z) for f in (folded, unfolded)]
  for a, b in zip(*map(jax.tree.leaves, grads)):
    np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


def test_spr_loss_uses_valid_windows_and_ema_target():
  cfg = tiny_config("spr")
  cfg.srl.spr.tau = 0.9
  method = make_method(cfg.srl)
  enc = ENCODER.init(jax.random.PRNGKey(0), jnp.zeros((1, 6)))
  state = method.init(jax.random.PRNGKey(1), SRLDims(6, 8, 2), enc)
  seq = jax.random.normal(jax.random.PRNGKey(2), (4, 4, 6))
  batch = {"seq_x": seq, "seq_action": jnp.ones((4, 3, 2)),
           "seq_valid": jnp.array([True, True, False, False])}
  loss = lambda b: method.loss(state.params, state.extra, _encode, enc, b,  # noqa: E731
                               jax.random.PRNGKey(3))[0]
  changed = dict(batch, seq_x=batch["seq_x"].at[2:].add(50.0))
  np.testing.assert_allclose(loss(batch), loss(changed), rtol=1e-5)
  assert float(loss(batch)) > 0.0
  none_valid = dict(batch, seq_valid=jnp.zeros(4, bool))
  assert float(loss(none_valid)) == 0.0
  aligned = make_method(cfg.srl, matmul_align=8)   # [z; a]: 10 inputs padded to 16
  grads = [jax.grad(lambda p, m=m: m.loss(p, state.extra, _encode, enc, batch,
                                          jax.random.PRNGKey(3))[0])(state.params)
           for m in (method, aligned)]
  for a, b in zip(*map(jax.tree.leaves, grads)):
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)
  moved = jax.tree.map(lambda p: p + 1.0, enc)
  extra = method.post_update(state.extra, state.params, moved)
  for t, o, n in zip(jax.tree.leaves(state.extra["target_encoder"]), jax.tree.leaves(moved),
                     jax.tree.leaves(extra["target_encoder"])):
    np.testing.assert_allclose(n, 0.9 * t + 0.1 * o, rtol=1e-6)


@pytest.mark.parametrize("name", ["pvp", "simsiam", "spr", "vae"])
def test_srl_layers_compute_in_the_networks_dtype(name):
  """With network.compute_dtype bfloat16 the method's own layers run bf16 matmuls
  (forward and backward) while the encoder here stays float32, and the loss differs from
  float32's by bf16 rounding only."""
  cfg = tiny_config(name)
  cfg.srl.pvp.predictor_hidden = cfg.srl.simsiam.predictor_hidden = 16
  methods = {d: make_method(cfg.srl, compute_dtype=d) for d in ("float32", "bfloat16")}
  enc = ENCODER.init(jax.random.PRNGKey(0), jnp.zeros((1, 6)))
  state = methods["float32"].init(jax.random.PRNGKey(1), SRLDims(6, 8, 2), enc)
  x = jax.random.normal(jax.random.PRNGKey(2), (32, 6))
  batch = {"x": x, "view_full": x, "view_masked": x.at[:, 4:].set(0.0),
           "seq_x": jax.random.normal(jax.random.PRNGKey(3), (32, 4, 6)),
           "seq_action": jnp.ones((32, 3, 2)), "seq_valid": jnp.ones(32, bool)}
  batch = {k: batch[k] for k in methods["float32"].batch_keys}

  def loss(method):
    return lambda p: method.loss(p, state.extra, _encode, enc, batch,
                                 jax.random.PRNGKey(4))[0]
  f32, bf16 = (loss(methods[d]) for d in ("float32", "bfloat16"))
  np.testing.assert_allclose(bf16(state.params), f32(state.params), rtol=5e-2, atol=2e-2)

  def matmul_operand_types(fn):  # per dot_general of the loss and its gradient
    text = jax.jit(jax.grad(fn)).lower(state.params).as_text()
    return re.findall(r"stablehlo\.dot_general.*: \(tensor<[^>]*x(\w+)>", text)
  f32_types, bf16_types = matmul_operand_types(f32), matmul_operand_types(bf16)
  assert set(f32_types) == {"f32"}
  # The same matmuls: the encoder's forwards stay float32 (its params are not
  # differentiated here), the method's layers run bf16 forward and backward.
  assert len(bf16_types) == len(f32_types)
  assert 2 <= bf16_types.count("bf16") < len(bf16_types)


# --- VAE and augmentations ---------------------------------------------------------

def test_vae_kl_matches_closed_form():
  mu = jnp.array([[0.5, -1.0]])
  logvar = jnp.array([[0.2, -0.7]])
  kl = gaussian_kl_to_standard(mu, logvar)
  var = np.exp(np.asarray(logvar))
  closed = 0.5 * np.sum(np.asarray(mu) ** 2 + var - 1 - np.asarray(logvar))
  np.testing.assert_allclose(kl, [closed], rtol=1e-6)
  # Monte Carlo E_q[log q - log p]
  eps = jax.random.normal(jax.random.PRNGKey(0), (200000, 2))
  z = mu + jnp.exp(0.5 * logvar) * eps
  log_q = jnp.sum(-0.5 * eps ** 2 - 0.5 * logvar, axis=-1)
  log_p = jnp.sum(-0.5 * z ** 2, axis=-1)
  np.testing.assert_allclose(jnp.mean(log_q - log_p), closed, rtol=2e-2)


def test_vae_reconstructs_the_observation():
  cfg = tiny_config("vae")
  method = make_method(cfg.srl)
  enc = ENCODER.init(jax.random.PRNGKey(0), jnp.zeros((1, 6)))
  state = method.init(jax.random.PRNGKey(1), SRLDims(6, 8, 2), enc)
  x = jax.random.normal(jax.random.PRNGKey(2), (16, 6))
  loss, (_, aux) = method.loss(state.params, state.extra, _encode, enc, {"x": x},
                               jax.random.PRNGKey(3))
  np.testing.assert_allclose(loss, aux["recon"] + cfg.srl.vae.beta * aux["kl"], rtol=1e-5)
  loss2, _ = method.loss(state.params, state.extra, _encode, enc, {"x": x + 3.0},
                         jax.random.PRNGKey(3))
  assert float(loss2) > float(loss)


def test_augmentations():
  x = jnp.ones((2000, 10))
  masked = aug.random_masking(0.1)(jax.random.PRNGKey(0), x)
  assert abs(float(jnp.mean(masked == 0)) - 0.1) < 0.01
  scaled = aug.random_amplitude_scaling(0.6, 1.2)(jax.random.PRNGKey(1), x)
  np.testing.assert_allclose(scaled.std(axis=1), 0.0, atol=1e-6)  # one factor per sample
  assert 0.6 <= float(scaled.min()) and float(scaled.max()) <= 1.2
  noisy = aug.gaussian_noise(1.0)(jax.random.PRNGKey(2), x)
  assert abs(float((noisy - x).std()) - 1.0) < 0.02
  assert aug.identity()(None, x) is x


@pytest.mark.parametrize("align,dtype,tol", [(1, "float32", 1e-5), (8, "float32", 1e-5),
                                             (8, "bfloat16", 3e-2)])
def test_encoder_views_reuse_the_first_layer_product(align, dtype, tol):
  """encode_with_views: the features of slot views of x (or of its first rows), computed
  from x's first-layer product, and their gradients equal `encode` of the materialised
  views."""
  net = ActorCritic(actor_dim=13, critic_dim=13, action_dim=2, policy_encoder_sizes=(16, 12, 8),
                    compute_dtype=dtype, matmul_align=align)
  params = net.init(jax.random.PRNGKey(0))["policy_encoder"]
  k = jax.random.split(jax.random.PRNGKey(1), 5)
  x = jax.random.normal(k[0], (32, 13))
  views = (SlotView(x, jax.random.normal(k[1], (32, 3)), (10, 11, 12)),  # trailing slot
           SlotView(x, jnp.zeros((32, 3)), (2, 3, 4)),                    # zeroed slot
           SlotView(x, jax.random.normal(k[2], (32, 2)), (7, 1)),         # scattered
           SlotView(x, jax.random.normal(k[4], (20, 3)), (10, 11, 12)))   # first 20 rows
  full = views[2].materialize()
  np.testing.assert_array_equal(full[:, [7, 1]], views[2].values)
  np.testing.assert_array_equal(np.delete(full, [1, 7], axis=1), np.delete(x, [1, 7], axis=1))
  np.testing.assert_array_equal(views[3].materialize()[:, :10], x[:20, :10])
  weights = jax.random.normal(k[3], (4 * 32 + 20, 8))

  def fused(p):
    z, zs = net.encode_with_views("policy_encoder", p, x, views)
    return jnp.concatenate([z, *zs])

  def plain(p):
    return jnp.concatenate([net.encode("policy_encoder", p, v) for v in
                            (x, *(v.materialize() for v in views))])

  scale = float(jnp.abs(plain(params)).max())
  np.testing.assert_allclose(fused(params), plain(params), rtol=tol, atol=tol * scale)
  grads = [jax.grad(lambda p, f=f: jnp.sum(weights * f(p)))(params) for f in (fused, plain)]
  for a, b in zip(*map(jax.tree.leaves, grads)):
    np.testing.assert_allclose(a, b, rtol=tol, atol=tol * float(jnp.abs(b).max()))


@pytest.mark.parametrize("target,next_step,proportion", [
    ("policy", False, 1.0), ("policy", True, 1.0), ("value", False, 1.0), ("value", True, 1.0),
    ("policy", False, 0.5), ("value", False, 0.5)])
def test_pvp_views_and_loss_in_the_trainer(target, next_step, proportion):
  """The views pair the privileged part by term name (s_t or s_{t+1}); only that part is
  stored per rollout, the views are the PPO input (its first rows with a data proportion
  < 1) or SlotViews of it, and the trainer's loss and gradients equal PPO + coef * PvP on
  the materialised views of the minibatch's first srl_rows(B) samples (in float32, to
  1e-5; the views' bf16 rounding is test_encoder_views_reuse_the_first_layer_product's)."""
  cfg = tiny_config("pvp")
  cfg.network.compute_dtype = "float32"
  cfg.srl.data_proportion = proportion
  cfg.srl.target_encoder = target
  cfg.srl.pvp.next_step_privileged = next_step
  trainer = make_trainer(cfg)
  key = trainer.encoder_key
  layout = trainer.env.obs_layout["privileged_state"]
  num_steps, num_envs = 3, 4
  k = jax.random.split(jax.random.PRNGKey(0), 6)
  nobs = {"state": jax.random.normal(k[0], (num_steps, num_envs, trainer.proprio_dim)),
          "privileged_state": jax.random.normal(k[1], (num_steps, num_envs,
                                                       trainer.privileged_dim))}
  next_nobs = {"state": nobs["state"], "privileged_state": jax.random.normal(
      k[2], nobs["privileged_state"].shape)}
  traj = {"action": jnp.zeros((num_steps, num_envs, 2)), "done": jnp.zeros((num_steps, num_envs))}
  inputs = {"policy_encoder": trainer.actor_input(nobs),
            "value_encoder": trainer.critic_input(nobs)}
  data = trainer._srl_data(nobs, inputs[key], traj, next_nobs if next_step else None)
  part = (next_nobs if next_step else nobs)["privileged_state"][..., layout.slice("base_lin_vel")]
  if target == "policy":
    slot = part.shape[-1]
    np.testing.assert_array_equal(inputs[key][..., -slot:], 0.0)   # the actor's zero slot
    np.testing.assert_array_equal(inputs[key][..., :-slot], nobs["state"])
    full = jnp.concatenate([nobs["state"], part], axis=-1)
    masked = inputs[key]
  else:
    priv = nobs["privileged_state"]
    full = priv.at[..., layout.slice("base_lin_vel")].set(part)
    masked = priv.at[..., layout.slice("base_lin_vel")].set(0.0)
  if target == "value" and not next_step:
    assert data == {}                       # the full view s_t is the PPO input
  else:
    assert set(data) == {"privileged_part"}
    np.testing.assert_array_equal(data["privileged_part"], part)

  flat = lambda x: x.reshape((num_steps * num_envs,) + x.shape[2:])  # noqa: E731
  size = num_steps * num_envs
  samples = ppo.PPOBatch(
      actor_obs=flat(inputs["policy_encoder"]), critic_obs=flat(inputs["value_encoder"]),
      action=jax.random.normal(k[3], (size, 2)), log_prob=jnp.zeros(size),
      mean=jnp.zeros((size, 2)), log_std=jnp.zeros((size, 2)), value=jnp.zeros(size),
      advantage=jax.random.normal(k[4], (size,)), target=jnp.ones(size))
  idx = jax.random.permutation(k[5], size)[:8]
  batch = jax.tree.map(lambda x: x[idx], samples)
  ppo_input = training._encoder_inputs(batch)[key]
  rows = trainer.srl_rows(8)
  assert rows == round(8 * proportion)
  srl_batch = trainer._srl_batch(data, ppo_input, idx[:rows], num_envs)
  shared_input = None
  for name in shared_input_keys(trainer.method, key):
    if name in srl_batch:
      shared_input = srl_batch[name]
      assert shared_input is ppo_input if rows == 8 else shared_input.shape[0] == rows
  for name in ("view_full", "view_masked"):
    if srl_batch[name] is not shared_input:
      assert isinstance(srl_batch[name], SlotView) and srl_batch[name].x is ppo_input
  np.testing.assert_allclose(_materialized(srl_batch["view_full"]), flat(full)[idx[:rows]])
  np.testing.assert_allclose(_materialized(srl_batch["view_masked"]), flat(masked)[idx[:rows]])

  learner = trainer._init_learner(jax.random.PRNGKey(1))
  extra = learner.srl.extra
  rng = jax.random.PRNGKey(2)
  coef = float(trainer.config.srl.coef)

  def shared(params, srl_params):
    total, (_, srl_loss, _, _) = trainer._loss(params, srl_params, extra, batch, srl_batch,
                                               rng)
    return total, srl_loss

  def direct(params, srl_params):
    ppo_total = trainer._loss(params, None, None, batch, None, rng)[0]
    views = {"view_full": flat(full)[idx[:rows]], "view_masked": flat(masked)[idx[:rows]]}
    encode = lambda p, x: trainer.net.encode(key, p, x)  # noqa: E731
    srl_loss = trainer.method.loss(srl_params, extra, encode, params[key], views, rng)[0]
    return ppo_total + coef * srl_loss, srl_loss

  results = [jax.value_and_grad(f, argnums=(0, 1), has_aux=True)(learner.params,
                                                               learner.srl.params)
             for f in (shared, direct)]
  (total, srl_loss), grads = results[0]
  (total_ref, srl_loss_ref), grads_ref = results[1]
  np.testing.assert_allclose(srl_loss, srl_loss_ref, rtol=1e-5)
  np.testing.assert_allclose(total, total_ref, rtol=1e-5)
  assert float(jnp.abs(grads[0][key]["params"]["dense_0"]["kernel"]).max()) > 0
  for a, b in zip(*map(jax.tree.leaves, (grads, grads_ref))):
    np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6 * float(jnp.abs(b).max()))


def _materialized(view):
  return view.materialize() if isinstance(view, SlotView) else view


class _CountingActorCritic(ActorCritic):
  """Counts encoder passes (and the slot views riding on them) while a step is traced."""

  def encode(self, name, encoder_params, x):
    _ENCODE_CALLS.append((name, 0))
    return super().encode(name, encoder_params, x)

  def encode_with_views(self, name, encoder_params, x, views):
    _ENCODE_CALLS.append((name, len(views)))
    return super().encode_with_views(name, encoder_params, x, views)


_ENCODE_CALLS = []


def _encoder_calls(cfg) -> dict:
  trainer = make_trainer(cfg)
  counting = _CountingActorCritic(**{f.name: getattr(trainer.net, f.name)
                                     for f in dataclasses.fields(trainer.net)})
  trainer = dataclasses.replace(trainer, net=counting, _run_cache={})
  _ENCODE_CALLS.clear()
  jax.eval_shape(trainer.train_step, trainer.init())
  names = ("policy_encoder", "value_encoder")
  return ({n: sum(c == n for c, _ in _ENCODE_CALLS) for n in names},
          {n: sum(v for c, v in _ENCODE_CALLS if c == n) for n in names})


@pytest.mark.parametrize("method,target,next_step,extra,views", [
    # PvP: one view is the PPO input, the other (both with next_step) a slot view of it
    ("pvp", "policy", False, {"policy_encoder": 0, "value_encoder": 0}, {"policy_encoder": 1}),
    ("pvp", "value", False, {"policy_encoder": 0, "value_encoder": 0}, {"value_encoder": 1}),
    ("pvp", "value", True, {"policy_encoder": 0, "value_encoder": 0}, {"value_encoder": 2}),
    ("vae", "policy", False, {"policy_encoder": 0, "value_encoder": 0}, {}),  # x: actor input
    ("simsiam", "policy", False, {"policy_encoder": 1, "value_encoder": 0}, {}),  # identity view
])
def test_srl_reuses_the_ppo_forward_features(method, target, next_step, extra, views):
  base, _ = _encoder_calls(tiny_config("none"))
  cfg = tiny_config(method)
  cfg.srl.target_encoder = target
  cfg.srl.pvp.next_step_privileged = next_step
  calls, view_calls = _encoder_calls(cfg)
  assert {k: calls[k] - base[k] for k in base} == extra
  assert {k: v for k, v in view_calls.items() if v} == views
