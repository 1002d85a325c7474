"""TDPOConfig.scan_unroll: time steps written out per trip of the rollout's scan change nothing
but the program (BENCHMARKS.md: loop trips cost launches on a GPU)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax import envs, for_env, init_train_state, make_iteration
from tdpo_jax.policy import init_policy
from tdpo_jax.rollout import rollout


@pytest.mark.parametrize("name", ["leg", "pendulum_nonlocal_20"])
def test_an_unrolled_time_loop_gives_the_same_rollout(x64, name):
    # a horizon no unroll divides (the scan's remainder trip), two branches with windows
    env = envs.make(name)
    params = init_policy(jax.random.PRNGKey(1), env.observation_size, env.action_size, (16, 16),
                         jnp.float64)  # fmt: skip
    params = jax.tree.map(lambda x: x + 0.3, params)  # act: a zero output layer would not
    offset = jnp.full((env.action_size,), 0.2)

    def run(unroll):
        def one_rollout(key):
            return rollout(env, params, key, horizon=41, discount=0.99,
                           branch_time=jnp.array([3, 17]), offset=offset, window=5,
                           unroll=unroll)  # fmt: skip

        return jax.jit(one_rollout)(jax.random.PRNGKey(7))

    one = run(1)
    assert np.abs(np.asarray(one.window_actions)).max() > 0
    for unroll in (2, 3):
        for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(run(unroll)), strict=True):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-12, atol=1e-12)


def test_an_iteration_with_an_unrolled_scan_gives_the_same_update(x64):
    env = envs.make("pendulum")
    updates = []
    for unroll in (1, 4):
        config, hparams = for_env(env, horizon=50, num_pairs=8, line_search_states=4,
                                  scan_unroll=unroll)  # fmt: skip
        start = init_train_state(env, config, jax.random.PRNGKey(0), hparams)
        state, metrics = jax.jit(make_iteration(env, config))(start, hparams)
        pairs = zip(jax.tree.leaves(state.params), jax.tree.leaves(start.params), strict=True)
        updates.append((np.concatenate([np.ravel(n - o) for n, o in pairs]), metrics))
    (one, one_metrics), (four, four_metrics) = updates
    # the rollouts agree to rounding, which CG's residual stop moves into the update's last
    # digits (as with the kernel: tests/algo/test_rollout_kernel.py)
    assert np.linalg.norm(one) > 0
    assert np.linalg.norm(four - one) <= 1e-7 * np.linalg.norm(one)
    np.testing.assert_allclose(four_metrics.normalized_payoff, one_metrics.normalized_payoff,
                               rtol=1e-12)  # fmt: skip


def test_a_bad_unroll_is_refused():
    with pytest.raises(ValueError, match="scan_unroll"):
        for_env(envs.make("pendulum"), scan_unroll=0)
    with pytest.raises(ValueError, match="scan_unroll.*kernel"):
        for_env(envs.make("pendulum"), rollout="kernel", scan_unroll=2)
