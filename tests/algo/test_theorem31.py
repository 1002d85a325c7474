"""Theorem 3.1: coverage-mode DeVine equals ∇_θ η through the dynamics as σ → 0."""

import jax
import jax.numpy as jnp
import pytest
from jax.flatten_util import ravel_pytree
from support.toy_envs import SmoothOscillator

from tdpo_jax.config import for_env
from tdpo_jax.policy import init_policy
from tdpo_jax.rollout import rollout
from tdpo_jax.surrogate import devine_gradient

HORIZON, DISCOUNT = 15, 0.95


@pytest.fixture
def setup(x64):
    env = SmoothOscillator(horizon=HORIZON)
    params = init_policy(jax.random.PRNGKey(0), 4, 2, (8, 8))
    # Scale the output layer up from the 1e-3 init gain so the policy acts and all blocks matter.
    params["fc3_mu"]["weight"] = params["fc3_mu"]["weight"] * 500
    key = jax.random.PRNGKey(1)

    def payoff(p):
        return rollout(env, p, key, horizon=HORIZON, discount=DISCOUNT).discounted_return

    true_gradient, _ = ravel_pytree(jax.grad(payoff)(params))
    return env, params, true_gradient


def compare(estimate, truth):
    flat, _ = ravel_pytree(estimate)
    cosine = flat @ truth / (jnp.linalg.norm(flat) * jnp.linalg.norm(truth))
    return float(cosine), float(jnp.linalg.norm(flat - truth) / jnp.linalg.norm(truth))


def test_coverage_gradient_matches_autodiff(setup):
    env, params, truth = setup
    config, hparams = for_env(env, perturbation="coverage", init_exploration_std=1e-5)
    gradient, batch = devine_gradient(env, params, jax.random.PRNGKey(2), config, hparams)
    assert batch.advantage.shape == (HORIZON * env.action_size,)
    cosine, rel_error = compare(gradient, truth)
    assert cosine > 0.999
    assert rel_error < 1e-3


def test_coverage_error_shrinks_with_sigma(setup):
    """A finite-difference estimator: the error is O(σ), so a 100× smaller σ is ≥ 10× closer."""
    env, params, truth = setup
    errors = []
    for sigma in (1e-2, 1e-4):
        config, hparams = for_env(env, perturbation="coverage", init_exploration_std=sigma)
        gradient, _ = devine_gradient(env, params, jax.random.PRNGKey(2), config, hparams)
        errors.append(compare(gradient, truth)[1])
    assert errors[1] < errors[0] / 10


def test_reference_estimator_is_aligned_with_true_gradient(setup):
    env, params, truth = setup
    config, hparams = for_env(env, num_pairs=2048, window=3, init_exploration_std=0.05)
    gradient, _ = devine_gradient(env, params, jax.random.PRNGKey(5), config, hparams)
    cosine, _ = compare(gradient, truth)
    assert cosine > 0.9
