"""PPO pieces on hand-computed cases: clipped losses, KL, adaptive lr, reward scaling."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from pvp_jax import ppo


def _batch(ratios, advantages, old_values, targets):
  actions = jnp.array([[0.0], [1.0]])
  new_log_prob = ppo.gaussian_log_prob(actions, jnp.zeros((2, 1)), jnp.zeros((1,)))
  return ppo.PPOBatch(
      actor_obs=jnp.zeros((2, 1)), critic_obs=jnp.zeros((2, 1)), action=actions,
      log_prob=new_log_prob - jnp.log(jnp.array(ratios)), mean=jnp.zeros((2, 1)),
      log_std=jnp.zeros((2, 1)), value=jnp.array(old_values), advantage=jnp.array(advantages),
      target=jnp.array(targets))


def test_clipped_losses_hand_computed():
  batch = _batch([1.5, 0.5], [1.0, -1.0], [0.0, 0.0], [1.0, 1.0])
  out = ppo.ppo_losses(jnp.zeros((2, 1)), jnp.zeros((1,)), jnp.array([0.5, -0.1]), batch,
                       clip_eps=0.2, value_clip=0.2)
  # surrogates: max(-1.5, -1.2) = -1.2 ; max(0.5, 0.8) = 0.8
  np.testing.assert_allclose(out["policy_loss"], (-1.2 + 0.8) / 2, rtol=1e-5)
  # values: max((0.5-1)^2, (0.2-1)^2) = 0.64 ; (-0.1-1)^2 = 1.21 (inside the clip)
  np.testing.assert_allclose(out["value_loss"], (0.64 + 1.21) / 2, rtol=1e-5)
  np.testing.assert_allclose(out["entropy"], 0.5 * (1 + math.log(2 * math.pi)), rtol=1e-6)
  np.testing.assert_allclose(out["kl"], 0.0, atol=1e-7)
  np.testing.assert_allclose(out["clip_fraction"], 1.0)
  total = ppo.ppo_total_loss(out, value_coef=1.0, entropy_coef=0.01)
  np.testing.assert_allclose(total, -0.2 + 0.925 - 0.01 * out["entropy"], rtol=1e-5)
  unclipped = ppo.ppo_losses(jnp.zeros((2, 1)), jnp.zeros((1,)), jnp.array([0.5, -0.1]),
                             batch, clip_eps=0.2, value_clip=0.0)
  np.testing.assert_allclose(unclipped["value_loss"], (0.25 + 1.21) / 2, rtol=1e-5)


def test_surrogate_gradient_vanishes_outside_clip():
  batch = _batch([1.5, 0.5], [1.0, -1.0], [0.0, 0.0], [1.0, 1.0])
  grad = jax.grad(lambda m: ppo.ppo_losses(m, jnp.zeros((1,)), jnp.zeros(2), batch, 0.2,
                                           0.2)["policy_loss"])(jnp.zeros((2, 1)))
  np.testing.assert_allclose(grad, 0.0, atol=1e-7)


def test_gaussian_kl_closed_form():
  kl = ppo.gaussian_kl(jnp.zeros((1,)), jnp.zeros((1,)), jnp.ones((1,)),
                       jnp.full((1,), math.log(2.0)))
  np.testing.assert_allclose(kl, math.log(2.0) + 2.0 / 8.0 - 0.5, rtol=1e-6)


def test_adaptive_lr_rule():
  rule = lambda lr, kl: float(ppo.adaptive_lr(jnp.float32(lr), jnp.float32(kl), 0.01, 1.5,  # noqa: E731
                                              1e-5, 1e-2))
  np.testing.assert_allclose(rule(1e-3, 0.03), 1e-3 / 1.5, rtol=1e-6)   # KL > 2 kl*
  np.testing.assert_allclose(rule(1e-3, 0.001), 1.5e-3, rtol=1e-6)      # KL < kl*/2
  np.testing.assert_allclose(rule(1e-3, 0.01), 1e-3, rtol=1e-6)         # in band
  np.testing.assert_allclose(rule(1.2e-5, 0.5), 1e-5, rtol=1e-6)        # floor
  np.testing.assert_allclose(rule(8e-3, 0.0), 1e-2, rtol=1e-6)          # cap
  np.testing.assert_allclose(rule(1e-3, float("nan")), 1e-3, rtol=1e-6)  # non-finite KL


def test_injected_lr_scales_the_step():
  opt = ppo.make_optimizer(1e-3, max_grad_norm=None)
  params = {"w": jnp.ones(3)}
  state = opt.init(params)
  grads = {"w": jnp.array([1.0, -2.0, 3.0])}
  small, _ = opt.update(grads, ppo.with_lr(state, 1e-3), params)
  large, _ = opt.update(grads, ppo.with_lr(state, 1e-2), params)
  np.testing.assert_allclose(large["w"], 10 * small["w"], rtol=1e-5)
  np.testing.assert_allclose(small["w"], -1e-3 * jnp.sign(grads["w"]), rtol=1e-3)


def test_reward_normalization_divides_by_return_std():
  rewards = jnp.ones((5, 2))
  dones = jnp.zeros((5, 2)).at[2, 1].set(1.0)
  state, scaled = ppo.normalize_rewards(ppo.reward_norm_init(2), rewards, dones, 0.5)
  returns = np.array([[1, 1.5, 1.75, 1.875, 1.9375], [1, 1.5, 1.75, 1, 1.5]]).T
  np.testing.assert_allclose(scaled, 1.0 / returns.std(), rtol=1e-4)
  # env 1 ended at t=2: its running return restarts
  np.testing.assert_allclose(state.returns, [1.9375, 1.5], rtol=1e-6)
