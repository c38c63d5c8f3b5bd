"""GAE and time-out bootstrapping against hand-computed numbers."""

import jax.numpy as jnp
import numpy as np

from pvp_jax.gae import bootstrap_timeouts, compute_gae


def test_gae_with_termination_and_timeout():
  # One env, T = 4: a termination at t=1 (no bootstrap) and a time-out at t=3
  # (bootstrapped with the true final state's value 1.5). gamma 0.9, lambda 0.8.
  gamma, lam = 0.9, 0.8
  rewards = jnp.array([[1.0], [2.0], [3.0], [4.0]])
  values = jnp.array([[0.5], [0.4], [0.3], [0.2]])
  dones = jnp.array([[0.0], [1.0], [0.0], [1.0]])
  truncations = jnp.array([[0.0], [0.0], [0.0], [1.0]])
  final_values = jnp.array([[9.0], [9.0], [9.0], [1.5]])  # only the truncated one counts
  last_value = jnp.array([0.7])  # unused: the episode ended at the last step
  r = bootstrap_timeouts(rewards, truncations, final_values, gamma)
  np.testing.assert_allclose(r[:, 0], [1.0, 2.0, 3.0, 4.0 + 0.9 * 1.5], rtol=1e-6)
  adv, ret = compute_gae(r, values, dones, last_value, gamma, lam)
  # delta3 = 5.35 - 0.2; delta2 = 3 + 0.9*0.2 - 0.3; delta1 = 2 - 0.4; delta0 = 1 + 0.9*0.4 - 0.5
  expected_adv = [0.86 + 0.72 * 1.6, 1.6, 2.88 + 0.72 * 5.15, 5.15]
  np.testing.assert_allclose(adv[:, 0], expected_adv, rtol=1e-5)
  np.testing.assert_allclose(ret[:, 0], np.array(expected_adv) + [0.5, 0.4, 0.3, 0.2], rtol=1e-5)


def test_gae_bootstraps_last_value_without_done():
  adv, ret = compute_gae(jnp.array([[1.0], [1.0]]), jnp.zeros((2, 1)), jnp.zeros((2, 1)),
                         jnp.array([2.0]), 0.9, 0.8)
  np.testing.assert_allclose(adv[:, 0], [1.0 + 0.72 * 2.8, 2.8], rtol=1e-6)
  np.testing.assert_allclose(ret, adv)


def test_gae_lambda_one_is_discounted_return():
  rewards = jnp.array([[1.0], [0.0], [2.0]])
  values = jnp.array([[0.3], [0.1], [0.2]])
  adv, ret = compute_gae(rewards, values, jnp.zeros((3, 1)), jnp.array([1.0]), 0.5, 1.0)
  np.testing.assert_allclose(ret[:, 0], [1 + 0.25 * 2 + 0.125, 0.5 * 2 + 0.25, 2 + 0.5],
                             rtol=1e-6)
