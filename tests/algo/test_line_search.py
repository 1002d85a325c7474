"""The line search never accepts a candidate that scores below c = 0 on the shared states."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree
from support.toy_envs import SmoothOscillator

from tdpo_jax.config import for_env
from tdpo_jax.line_search import line_search, select_coefficient
from tdpo_jax.policy import init_policy
from tdpo_jax.rollout import rollout
from tdpo_jax.trust_region import line_search_coefficients, max_step_scale


def test_reference_coefficients():
    expected = [0, 1e-5, 5.179e-5, 2.683e-4, 1.389e-3, 7.197e-3, 3.728e-2, 0.19307, 1.0]
    np.testing.assert_allclose(line_search_coefficients(9), expected, rtol=1e-3)
    with pytest.raises(ValueError, match="num_coefs=1"):
        line_search_coefficients(1)


def test_max_step_scale_is_the_reference_rule():
    _, hparams = for_env(SmoothOscillator(), wasserstein_coef=4.0, trust_region_radius=10.0)
    assert float(max_step_scale(jnp.asarray(1.0), hparams)) == pytest.approx(0.25)
    assert float(max_step_scale(jnp.asarray(1e4), hparams)) == pytest.approx(10.0 / 100.0)


def test_selection_never_below_zero_step():
    payoffs = jax.random.normal(jax.random.PRNGKey(0), (500, 9, 24))
    payoffs = payoffs.at[::2, 1:].add(-3.0)  # half the cases: every step is worse than c = 0
    chosen = jax.vmap(select_coefficient)(payoffs)
    means = payoffs.mean(axis=2)
    assert jnp.all(means[jnp.arange(500), chosen] >= means[:, 0])
    assert jnp.all(chosen[::2] == 0)


@pytest.mark.parametrize("sign", [+1.0, -1.0])
def test_line_search_on_rollouts(x64, sign):
    env = SmoothOscillator(horizon=25, fixed_init=False)
    config, hparams = for_env(env, line_search_states=6)
    params = init_policy(jax.random.PRNGKey(0), 4, 2, (8, 8))
    flat, unravel = ravel_pytree(params)
    key = jax.random.PRNGKey(7)

    def payoff(p, k):
        return rollout(env, p, k, horizon=25, discount=hparams.discount).discounted_return

    # Along +gradient some step helps; along −gradient every step hurts, so c = 0 must win.
    keys = jax.random.split(key, 6)
    grad = ravel_pytree(
        jax.grad(lambda p: jnp.mean(jax.vmap(lambda k: payoff(p, k))(keys)))(params)
    )[0]
    direction = sign * grad / jnp.linalg.norm(grad)
    new_params, info = line_search(env, params, direction, jnp.asarray(1.0), key, config, hparams)
    means = info.payoffs.mean(axis=1)
    # c = 0 is the current policy scored on the same states as every other candidate.
    np.testing.assert_allclose(
        info.payoffs[0], jax.vmap(lambda k: payoff(params, k))(keys), rtol=1e-12
    )
    assert means[info.best_index] >= means[0]
    if sign > 0:
        assert float(info.best_coef) > 0
    else:
        assert float(info.best_coef) == 0.0
        np.testing.assert_array_equal(ravel_pytree(new_params)[0], flat)
