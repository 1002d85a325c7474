"""The one scorer (`tdpo_jax.scoring`): the env's metric, the fixed initial states, and the same
number as `evaluate_policy`."""

import jax
import numpy as np
import pytest
from support.toy_envs import Integrator, SmoothOscillator

from tdpo_jax import envs
from tdpo_jax.evaluate import evaluate_policy
from tdpo_jax.policy import init_policy
from tdpo_jax.scoring import Scoring, env_metric, score, scoring_for


def _acting_policy(env, seed=1):
    params = init_policy(jax.random.PRNGKey(seed), env.observation_size, env.action_size, (8,))
    return jax.tree.map(lambda x: x * 50.0, params)  # TDPO's init acts almost not at all


@pytest.mark.parametrize("discount", [0.9, 1.0])
def test_score_is_evaluate_policys_payoff_on_the_same_initial_states(x64, discount):
    env = SmoothOscillator(horizon=12, fixed_init=False)
    params = _acting_policy(env)
    scoring = Scoring(horizon=12, discount=discount, episodes=5, seed=3)
    stats = evaluate_policy(env, params, jax.random.PRNGKey(3), 5, 12, discount)
    got = float(jax.jit(lambda p: score(env, p, scoring))(params))
    np.testing.assert_allclose(got, stats["normalized_discounted_payoff"], rtol=1e-12)
    other_states = float(score(env, params, scoring._replace(seed=4)))
    assert abs(got - other_states) > 1e-6


def test_scoring_for_takes_the_env_metric_unless_told():
    # The stand-up pendulum trains at γ = 0.95 and is scored at Table 3's 0.99.
    env = envs.make("pendulum")
    assert env.tdpo_defaults["discount"] == 0.95
    assert env_metric(env) == (200, 0.99)
    assert scoring_for(env) == Scoring(200, 0.99, 64, 0)
    assert scoring_for(env, 8, 5, horizon=50, discount=0.9) == Scoring(50, 0.9, 8, 5)
    leg = scoring_for(envs.make("leg_100hz"))  # no payoff_discount: the training discount
    assert (leg.horizon, leg.discount) == (200, 0.99)


@pytest.mark.parametrize(
    "env, changes, message",
    [
        (Integrator(), {}, "has no tdpo_defaults: pass --horizon and --discount"),
        (SmoothOscillator(), {"discount": 1.5}, "0 < discount ≤ 1"),
        (SmoothOscillator(), {"horizon": 0}, "horizon ≥ 1"),
        (SmoothOscillator(), {"episodes": 0}, "episodes must be ≥ 1"),
    ],
)
def test_scoring_for_refuses_what_it_cannot_score(env, changes, message):
    with pytest.raises(ValueError, match=message):
        scoring_for(env, **changes)
