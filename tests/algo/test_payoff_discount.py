"""Training with one γ and logging the env's payoff metric with another (`payoff_discount`)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support.settings import SMALL
from support.toy_envs import SmoothOscillator

from tdpo_jax import envs
from tdpo_jax.config import for_env
from tdpo_jax.evaluate import env_metric
from tdpo_jax.iteration import init_train_state, make_iteration
from tdpo_jax.policy import init_policy
from tdpo_jax.rollout import rollout

# No line search and a short CG: the logged payoff does not depend on them, and it compiles fast.
FAST = {**SMALL, "line_search": False, "cg_max_iterations": 2}


def first_metrics(env, discounts, **settings):
    """Metrics of the first iteration for each training γ in `discounts` (one compile)."""
    config, hparams = for_env(env, **settings)
    iteration = jax.jit(make_iteration(env, config))
    metrics = []
    for discount in discounts:
        lane = jax.tree.map(jnp.asarray, hparams._replace(discount=discount))
        state = init_train_state(env, config, jax.random.PRNGKey(0), lane)
        metrics.append(iteration(state, lane)[1])
    return metrics


def test_logged_payoff_uses_the_payoff_discount_not_the_training_one():
    with jax.enable_x64(True):
        env = SmoothOscillator(horizon=15, fixed_init=False)
        # The base rollouts do not depend on γ (greedy, same reset keys), so training at 0.9 and
        # logging at 0.97 must log exactly what training and logging at 0.97 logs.
        (mixed,) = first_metrics(env, [0.9], **FAST, payoff_discount=0.97)
        plain, other = first_metrics(env, [0.97, 0.9], **FAST)
        np.testing.assert_allclose(mixed.normalized_payoff, plain.normalized_payoff, rtol=1e-12)
        assert abs(float(mixed.normalized_payoff - other.normalized_payoff)) > 1e-3
        # ... while the advantages are the training γ's.
        np.testing.assert_allclose(mixed.advantage_mean, other.advantage_mean, rtol=1e-12)


def test_rollout_payoff_discount_leaves_the_branch_return_at_the_training_discount():
    with jax.enable_x64(True):
        env = SmoothOscillator(horizon=12, fixed_init=False)
        params = init_policy(jax.random.PRNGKey(1), 4, 2, (8,))
        params = jax.tree.map(lambda x: x * 50.0, params)  # a policy that acts
        key, offset = jax.random.PRNGKey(2), jnp.array([0.3, -0.2])
        common = dict(branch_time=3, offset=offset, window=2)
        mixed = rollout(env, params, key, horizon=12, discount=0.8, payoff_discount=0.95, **common)
        at_train = rollout(env, params, key, horizon=12, discount=0.8, **common)
        at_payoff = rollout(env, params, key, horizon=12, discount=0.95, **common)
        np.testing.assert_allclose(mixed.discounted_return, at_payoff.discounted_return, rtol=1e-12)
        np.testing.assert_allclose(mixed.branch_return, at_train.branch_return, rtol=1e-12)
        assert abs(float(at_train.discounted_return - at_payoff.discounted_return)) > 1e-3


@pytest.mark.parametrize("name", ["pendulum", "pendulum_5x", "pendulum_delay_3"])
def test_stand_up_pendulums_are_scored_at_table_3_discount_whatever_they_train_at(name):
    env = envs.make(name)
    horizon, discount = env_metric(env)
    assert horizon == env.config.episode_length
    assert discount == env.config.discount  # Table 3: 0.99 / 0.998 / 0.9996
    assert env.tdpo_defaults["discount"] < discount  # trains with a shorter horizon
    config, _ = for_env(env)
    assert config.payoff_discount == discount
