"""Branch sampling on an env that terminates early: where the branch times land, the importance
weight that keeps the 'alive' estimator's expectation, the reference's stepper rule, the default."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support.toy_envs import FallingPole

from tdpo_jax import devine, envs, explorer
from tdpo_jax.config import for_env
from tdpo_jax.iteration import init_train_state, make_iteration, steps_per_iteration
from tdpo_jax.policy import init_policy
from tdpo_jax.surrogate import sample_weights, surrogate


def wrapped_pmf(discount: float, horizon: int, window: int) -> np.ndarray:
    """P(t) of t̃ mod (T − L + 1), t̃ ~ Geometric(1 − γ) on {1, 2, …}, by brute force."""
    m = horizon - window + 1
    n = np.arange(1, 200 * m)
    return np.bincount(n % m, weights=discount ** (n - 1) * (1 - discount), minlength=m)


@pytest.fixture
def setup(x64):
    env = FallingPole(horizon=40)
    params = init_policy(jax.random.PRNGKey(0), 2, 1, (8, 8))
    params["fc3_mu"]["weight"] = params["fc3_mu"]["weight"] * 300  # a policy that acts
    config, hparams = for_env(env, num_pairs=64, window=3, init_exploration_std=0.3)
    log_std = jnp.full((1,), jnp.log(hparams.init_exploration_std))
    return env, params, config, hparams, log_std


def test_branch_time_cdf_is_the_wrapped_geometric_law(x64):
    for discount, horizon, window in [(0.99, 60, 5), (0.9, 30, 1), (0.999, 1010, 10)]:
        cdf = devine.branch_time_cdf(jnp.asarray(discount), horizon, window, jnp.float64)
        exact = np.cumsum(wrapped_pmf(discount, horizon, window))
        np.testing.assert_allclose(cdf, exact, rtol=1e-12, atol=1e-15)


def test_alive_times_follow_the_law_conditioned_on_the_alive_steps(x64):
    discount, horizon, window = 0.99, 60, 5  # T(1 − γ) = 0.6: 55 % of the mass wraps around
    pmf = wrapped_pmf(discount, horizon, window)
    lives = np.array([1, 2, 7, 30, 56, 57, 60])  # 56 = T − L + 1: no truncation from there on
    alive = jnp.asarray(np.repeat(lives, 40_000))
    times, weights = devine.alive_branch_times(
        jax.random.PRNGKey(0), alive, jnp.asarray(discount), horizon, window, jnp.float64
    )
    times, weights = np.asarray(times), np.asarray(weights)
    assert times.dtype == np.int32
    allowed = np.minimum(np.asarray(alive), pmf.size)
    assert np.all((times >= 0) & (times < allowed))
    for life in lives:
        rows = np.asarray(alive) == life
        kept = min(life, pmf.size)
        np.testing.assert_allclose(weights[rows], pmf[:kept].sum(), rtol=1e-12)
        expected = rows.sum() * pmf[:kept] / pmf[:kept].sum()
        counts = np.bincount(times[rows], minlength=kept)
        if kept > 1:  # χ² with kept − 1 degrees of freedom, 6 standard deviations
            chi2 = np.sum((counts - expected) ** 2 / expected)
            assert chi2 < kept - 1 + 6 * np.sqrt(2 * (kept - 1)), life
    assert np.any(times == 0)  # P(0) = 1.3 %: t̃ = 56, 112, …


def reference_stepper(draw: int, alive: int, horizon: int, window: int) -> int:
    """xpo.py:1347-1381 for one pair (d2 = 2): done at step d = A − 1 before t replays the
    episode with t̃ mod (d + 2 − d1); Python's % by ≤ 0 is the case we map to t = 0."""
    reset_idx = draw % (horizon + 1 - window)
    done_step = alive - 1
    if done_step < reset_idx:
        modulus = done_step + 2 - window
        reset_idx = draw % modulus if modulus > 0 else 0
    return reset_idx


def test_rewrap_is_the_reference_stepper_rule():
    horizon, window = 50, 4
    draws = jax.random.geometric(jax.random.PRNGKey(0), 0.05, (2000,), dtype=jnp.int32)
    alive = jax.random.randint(jax.random.PRNGKey(1), (2000,), 1, horizon + 1)
    times = devine.rewrap_branch_times(draws, alive, horizon, window)
    expected = [
        reference_stepper(int(d), int(a), horizon, window)
        for d, a in zip(draws, alive, strict=True)
    ]
    np.testing.assert_array_equal(times, expected)
    draws, alive, times = np.asarray(draws), np.asarray(alive), np.asarray(times)
    moved = draws % (horizon - window + 1) >= alive
    assert 0.1 < moved.mean() < 0.9
    assert np.all(times[moved] + window <= np.maximum(alive[moved], window))  # the window fits


def test_pairs_branching_after_the_end_have_exactly_zero_advantage(setup):
    env, params, config, hparams, log_std = setup
    batch = devine.sample(env, params, log_std, jax.random.PRNGKey(1), config, hparams)
    ended = np.asarray(batch.branch_time >= batch.base_steps)
    assert 0.2 < ended.mean() < 0.9  # the toy wastes pairs the way inverted_pendulum does
    assert np.all(np.asarray(batch.advantage)[ended] == 0.0)
    assert np.all(np.asarray(sample_weights(batch))[ended] == 0.0)
    assert np.all(np.asarray(batch.advantage)[~ended] != 0.0)  # smooth reward: all others count
    alive = devine.sample(
        env, params, log_std, jax.random.PRNGKey(1),
        dataclasses.replace(config, branch_sampling="alive"), hparams,
    )  # fmt: skip
    assert np.all(np.asarray(alive.branch_time < alive.base_steps))
    assert np.all(np.asarray(alive.advantage) != 0.0)
    # the same initial states and offsets (common random numbers), hence the same A_i
    np.testing.assert_array_equal(alive.base_steps, batch.base_steps)
    np.testing.assert_array_equal(alive.offset, batch.offset)


def per_pair_gradients(params, batch) -> np.ndarray:
    """[N, P] rows v_i with g = mean_i v_i (one surrogate row each)."""

    def one(row):
        single = jax.tree.map(lambda x: x[None], row)
        flat, _ = jax.flatten_util.ravel_pytree(jax.grad(surrogate)(params, single))
        return flat

    return np.asarray(jax.vmap(one)(batch))


def test_alive_weights_keep_the_horizon_expectation(setup):
    """E[g] is the same under 'horizon' and 'alive' (the weight c_i = P(t < A_i)), and the second
    moment is c_i times smaller; without the weight the alive estimator is biased. z-tests over
    24k pairs, with the same initial states and offsets in both (one key)."""
    env, params, config, hparams, log_std = setup
    config = dataclasses.replace(config, num_pairs=24_000)
    key = jax.random.PRNGKey(3)
    rows = {}
    for mode in ("horizon", "alive"):
        mode_config = dataclasses.replace(config, branch_sampling=mode)
        batch = jax.jit(lambda p, k, c=mode_config: devine.sample(env, p, log_std, k, c, hparams))(
            params, key
        )
        rows[mode] = per_pair_gradients(params, batch)
        if mode == "alive":
            weights = np.asarray(batch.sample_weight)
    horizon, alive = rows["horizon"], rows["alive"]
    unweighted = alive / weights[:, None]

    def z_scores(a, b):
        error = np.sqrt(a.var(0) / len(a) + b.var(0) / len(b))
        return np.abs(a.mean(0) - b.mean(0)) / np.maximum(error, 1e-30)

    assert 0.2 < weights.mean() < 0.9
    assert z_scores(horizon, alive).max() < 4.5  # 105 parameters: P(max |z| > 4.5) ≈ 1e-3
    assert z_scores(horizon, unweighted).max() > 8.0  # the test has the power to see a bias
    # E[(c f)² | s₀] = c·E_P[f² | s₀]: the pairs share s₀ (so A_i and c_i) in both batches
    alive_sq, horizon_sq = (alive**2).sum(1), (horizon**2).sum(1)
    assert z_scores(alive_sq[:, None], (weights * horizon_sq)[:, None]).max() < 4.5
    assert alive_sq.mean() < 0.95 * horizon_sq.mean()


def test_default_draws_as_before_and_counts(setup):
    env, params, config, hparams, log_std = setup
    key = jax.random.PRNGKey(2)
    batch = devine.sample(env, params, log_std, key, config, hparams)
    expected = devine.branch_times(
        jax.random.split(key, 3)[0], config.num_pairs, hparams.discount, 40, 3
    )
    np.testing.assert_array_equal(batch.branch_time, expected)
    assert np.all(np.asarray(batch.sample_weight) == 1.0)
    assert config.branch_sampling == "horizon"
    assert devine.num_rollouts(config, 1) == 2 * 64
    for mode in ("alive", "rewrap"):
        shared = dataclasses.replace(config, branch_sampling=mode, branches_per_base=4)
        assert devine.num_rollouts(shared, 1) == 64 + 16 + 16  # the bases' first pass counts
        assert steps_per_iteration(shared, 1) == (96 + 9 * 24) * 40


def test_an_alive_iteration_weights_the_explorer_too(setup):
    env, _, config, hparams, _ = setup
    config = dataclasses.replace(config, branch_sampling="alive", line_search=False)
    state = init_train_state(env, config, jax.random.PRNGKey(0), hparams)
    new_state, metrics = jax.jit(make_iteration(env, config))(state, hparams)
    assert not bool(metrics.rejected)
    assert metrics.env_steps.low == steps_per_iteration(config, 1) == (64 * 3) * 40
    key_sample = jax.random.split(state.key, 3)[1]
    batch = devine.sample(env, state.params, state.explorer.log_std, key_sample, config, hparams)
    assert float(jnp.min(batch.sample_weight)) < 1.0
    expected = explorer.update_explorer(
        state.explorer, batch.offset, batch.sample_weight * batch.advantage, hparams.explorer_lr
    )
    np.testing.assert_allclose(new_state.explorer.log_std, expected.log_std, rtol=1e-12)


def test_kernel_samples_alive_times_as_the_scan(x64):
    """The pendulum ends its episode at step 30 of a 60-step horizon: A_i = 30 on every lane."""
    env = envs.make("pendulum", episode_length=30)
    params = init_policy(jax.random.PRNGKey(1), env.observation_size, 1, dtype=jnp.float64)
    params["fc3_mu"]["weight"] = params["fc3_mu"]["weight"] * 300
    batches = {}
    for method in ("scan", "kernel"):
        config, hparams = for_env(env, horizon=60, num_pairs=32, branch_sampling="alive",
                                  rollout=method, rollout_block=16)  # fmt: skip
        log_std = jnp.full((1,), jnp.log(hparams.init_exploration_std))
        batches[method] = devine.sample(
            env, params, log_std, jax.random.PRNGKey(4), config, hparams
        )
    scan, kernel = batches["scan"], batches["kernel"]
    assert np.all(np.asarray(scan.base_steps) == 30)
    assert np.all(np.asarray(scan.branch_time) < 30)
    np.testing.assert_array_equal(scan.branch_time, kernel.branch_time)
    np.testing.assert_array_equal(scan.sample_weight, kernel.sample_weight)
    np.testing.assert_allclose(kernel.advantage, scan.advantage, rtol=1e-10, atol=1e-10)


def test_branch_sampling_is_validated(setup):
    env = setup[0]
    with pytest.raises(ValueError, match="branch_sampling"):
        for_env(env, perturbation="coverage", branch_sampling="alive")
    with pytest.raises(ValueError, match="branch_sampling"):
        for_env(env, branch_sampling="uniform")
