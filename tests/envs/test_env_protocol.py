"""Every registered env keeps the protocol the trainer and Brax's wrappers rely on (envs/base.py).

One jit per env (reset + 5 steps, float32). The MJX envs' compiles dominate the time; their cases
are marked slow, so `pytest -m "not slow"` checks the pure-JAX envs in seconds.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import Env

from tdpo_jax import envs

REQUIRED_DEFAULTS = {
    "horizon",
    "discount",
    "wasserstein_coef",
    "trust_region_radius",
    "init_exploration_std",
}
OPTIONAL_DEFAULTS = {"num_pairs", "window", "cg_damping", "payoff_discount", "line_search_states"}
INT_DEFAULTS = {"horizon", "num_pairs", "window", "line_search_states"}
NUM_STEPS = 5


def short_rollout(env: Env, key: jax.Array):
    """reset(key) and NUM_STEPS steps under a constant small action: (initial state, states)."""
    action = jnp.full((env.action_size,), 0.1)

    def step(state, _):
        state = env.step(state, action)
        return state, state

    initial = env.reset(key)
    return initial, jax.lax.scan(step, initial, None, length=NUM_STEPS)[1]


def leaves_equal(a, b) -> bool:
    return all(
        np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def jit_cases() -> list:
    """Every registered name; MJX-backed ones (15-35 s of compile each on CPU) marked slow."""
    return [
        pytest.param(name, marks=[pytest.mark.slow] if envs.make(name).backend == "mjx" else [])
        for name in envs.registered()
    ]


@pytest.mark.parametrize("name", jit_cases())
def test_reset_and_step_under_jit(name):
    env = envs.make(name)
    assert isinstance(env, Env) and isinstance(env.backend, str)
    assert isinstance(env.observation_size, int) and isinstance(env.action_size, int)
    run = jax.jit(lambda key: short_rollout(env, key))
    initial, states = run(jax.random.PRNGKey(0))

    assert initial.obs.shape == (env.observation_size,)
    assert states.obs.shape == (NUM_STEPS, env.observation_size)
    assert states.reward.shape == (NUM_STEPS,) and states.done.shape == (NUM_STEPS,)
    assert initial.reward.shape == () and initial.done.shape == ()
    assert initial.obs.dtype == jnp.float32 and states.reward.dtype == jnp.float32
    assert set(initial.metrics) == set(states.metrics)
    for leaf in jax.tree.leaves((initial, states)):
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            assert jnp.all(jnp.isfinite(leaf))
    assert jnp.all((states.done == 0.0) | (states.done == 1.0))

    # All randomness comes from the key: the same key replays, another key starts elsewhere.
    again = run(jax.random.PRNGKey(0))
    assert leaves_equal((initial, states), again)
    other = run(jax.random.PRNGKey(1))
    assert not leaves_equal(
        (initial.obs, initial.pipeline_state), (other[0].obs, other[0].pipeline_state)
    )


@pytest.mark.parametrize("name", envs.registered())
def test_tdpo_defaults_are_valid(name):
    defaults = envs.make(name).tdpo_defaults
    assert REQUIRED_DEFAULTS <= set(defaults) <= REQUIRED_DEFAULTS | OPTIONAL_DEFAULTS
    for key, value in defaults.items():
        if key in INT_DEFAULTS:
            assert isinstance(value, int) and not isinstance(value, bool) and value >= 1, key
        else:
            assert isinstance(value, float) and np.isfinite(value) and value > 0.0, key
    assert 0.0 < defaults["discount"] < 1.0
    assert 0.0 < defaults.get("payoff_discount", defaults["discount"]) < 1.0
    assert defaults.get("window", 1) <= defaults["horizon"]


def test_unknown_name_lists_the_registered_ones():
    with pytest.raises(ValueError, match="nope") as error:
        envs.make("nope")
    assert all(name in str(error.value) for name in ("pendulum", "pendulum_nlr_v8"))


def test_unknown_option_is_named_with_the_valid_ones():
    with pytest.raises(ValueError, match="bogus") as error:
        envs.make("pendulum", bogus=1)
    assert all(field in str(error.value) for field in ("dt", "episode_length", "action_delay"))
