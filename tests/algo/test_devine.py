"""DeVine sampling: exact zero advantage, vmapped = single branch, shared prefix, branch times."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support.toy_envs import SmoothOscillator

from tdpo_jax import devine
from tdpo_jax.config import for_env
from tdpo_jax.policy import init_policy
from tdpo_jax.rollout import rollout
from tdpo_jax.surrogate import sample_weights, surrogate_gradient


@pytest.fixture
def setup(x64):
    env = SmoothOscillator(horizon=30, fixed_init=False)
    params = init_policy(jax.random.PRNGKey(0), 4, 2, (8, 8))
    params["fc3_mu"]["weight"] = params["fc3_mu"]["weight"] * 300
    config, hparams = for_env(env, num_pairs=16, window=4, init_exploration_std=0.3)
    return env, params, config, hparams


def log_std(hparams, size=2):
    return jnp.full((size,), jnp.log(hparams.init_exploration_std))


def test_zero_perturbation_gives_exactly_zero_advantage(setup):
    env, params, config, hparams = setup
    batch = devine.sample(
        env, params, jnp.full((2,), -jnp.inf), jax.random.PRNGKey(1), config, hparams
    )
    assert jnp.all(batch.offset == 0)
    assert jnp.all(batch.advantage == 0.0)
    assert jnp.all(sample_weights(batch) == 0.0)
    gradient = surrogate_gradient(params, batch)
    assert all(bool(jnp.all(leaf == 0)) for leaf in jax.tree.leaves(gradient))


def test_vmapped_branch_equals_single_branch(setup):
    env, params, config, hparams = setup
    key = jax.random.PRNGKey(2)
    batch = devine.sample(env, params, log_std(hparams), key, config, hparams)
    reset_keys = jax.random.split(jax.random.split(key, 3)[2], config.num_pairs)
    for i in (0, 7, 15):
        kwargs = dict(
            horizon=config.horizon,
            discount=hparams.discount,
            branch_time=batch.branch_time[i],
            window=config.window,
        )
        base = rollout(env, params, reset_keys[i], **kwargs)
        pert = rollout(env, params, reset_keys[i], offset=batch.offset[i], **kwargs)
        np.testing.assert_allclose(
            pert.branch_return - base.branch_return, batch.advantage[i], rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(base.window_obs, batch.obs[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            pert.window_actions, batch.perturbed_actions[i], rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(
            base.discounted_return, batch.base_discounted_return[i], rtol=1e-12
        )


def test_base_and_perturbed_coincide_before_branch_time(setup):
    env, params, config, hparams = setup
    key = jax.random.PRNGKey(3)
    offset = jnp.array([0.5, -0.7])
    branch = 12
    kwargs = dict(discount=hparams.discount, branch_time=branch, window=config.window)
    base = rollout(env, params, key, horizon=branch, **kwargs)
    pert = rollout(env, params, key, horizon=branch, offset=offset, **kwargs)
    assert base.discounted_return == pert.discounted_return  # steps 0..branch−1: bit-identical
    base = rollout(env, params, key, horizon=branch + 1, **kwargs)
    pert = rollout(env, params, key, horizon=branch + 1, offset=offset, **kwargs)
    assert base.discounted_return != pert.discounted_return  # step `branch` is perturbed
    # The first window step sees the same observation, and δ there is exactly the offset.
    full = dict(horizon=config.horizon, **kwargs)
    base = rollout(env, params, key, **full)
    pert = rollout(env, params, key, offset=offset, **full)
    np.testing.assert_array_equal(base.window_obs[0], pert.window_obs[0])
    np.testing.assert_allclose(pert.window_actions[0] - base.window_actions[0], offset, rtol=1e-12)


def test_branch_times_follow_the_wrapped_geometric_law(x64):
    discount, horizon, window = 0.99, 5000, 10
    times = devine.branch_times(
        jax.random.PRNGKey(0), 200_000, jnp.asarray(discount), horizon, window
    )
    assert int(times.min()) >= 0 and int(times.max()) <= horizon - window
    # Without wrap-around (T ≫ 1/(1−γ)) the mean of t̃ ∈ {1, 2, …} is 1/(1−γ) = 100.
    assert abs(float(times.mean()) - 100.0) < 1.5
    short = devine.branch_times(jax.random.PRNGKey(1), 200_000, jnp.asarray(0.999), 1010, 10)
    # T(1−γ) ≈ 1: much of the mass wraps around. Exact law: P(t = s) = Σ_k P(t̃ = s + 1001k).
    n = np.arange(1, 60_000)
    pmf = 0.999 ** (n - 1) * 0.001
    exact = np.bincount(n % 1001, weights=pmf, minlength=1001)
    empirical = np.bincount(np.asarray(short), minlength=1001) / short.size
    assert abs(empirical[:101].sum() - exact[:101].sum()) < 0.005
    assert abs(empirical[500:].sum() - exact[500:].sum()) < 0.005


def test_coverage_mode_covers_every_step_and_dimension(setup):
    env, params, _, hparams = setup
    config, hparams = for_env(env, perturbation="coverage", init_exploration_std=1e-3)
    batch = devine.sample(env, params, log_std(hparams), jax.random.PRNGKey(4), config, hparams)
    pairs = {
        (int(t), int(jnp.argmax(jnp.abs(o))))
        for t, o in zip(batch.branch_time, batch.offset, strict=True)
    }
    assert pairs == {(t, j) for t in range(config.horizon) for j in range(2)}
    assert jnp.all(jnp.count_nonzero(batch.offset, axis=1) == 1)
    np.testing.assert_allclose(
        batch.sample_weight, batch.advantage.size * hparams.discount**batch.branch_time
    )


@pytest.mark.parametrize("per_base", [2, 4])
def test_shared_base_branches_equal_their_own_pairs(setup, per_base):
    """K branches on one base: each advantage is its branch minus ITS base at ITS t_i, exactly."""
    env, params, config, hparams = setup
    config = dataclasses.replace(config, branches_per_base=per_base)
    key = jax.random.PRNGKey(4)
    batch = devine.sample(env, params, log_std(hparams), key, config, hparams)
    base_keys = jax.random.split(jax.random.split(key, 3)[2], config.num_pairs // per_base)
    assert len(set(np.asarray(batch.branch_time).tolist())) > config.num_pairs // per_base
    for i in range(config.num_pairs):
        kwargs = dict(horizon=config.horizon, discount=hparams.discount,
                      branch_time=batch.branch_time[i], window=config.window)  # fmt: skip
        base = rollout(env, params, base_keys[i // per_base], **kwargs)
        pert = rollout(env, params, base_keys[i // per_base], offset=batch.offset[i], **kwargs)
        np.testing.assert_allclose(
            pert.branch_return - base.branch_return, batch.advantage[i], rtol=1e-11, atol=1e-11
        )
        np.testing.assert_allclose(base.window_obs, batch.obs[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(base.window_actions, batch.base_actions[i], rtol=1e-12)
        np.testing.assert_allclose(pert.window_actions, batch.perturbed_actions[i], rtol=1e-12)
        np.testing.assert_allclose(base.discounted_return, batch.base_discounted_return[i])
    # counted_steps counts each base trajectory once
    assert int(jnp.sum(batch.base_steps)) == config.num_pairs // per_base * config.horizon


def test_shared_base_is_validated(setup):
    env, _, config, hparams = setup
    from tdpo_jax.config import validate

    with pytest.raises(ValueError, match="branches_per_base=3"):
        validate(dataclasses.replace(config, branches_per_base=3), hparams)  # 16 % 3 ≠ 0
    with pytest.raises(ValueError, match="branches_per_base=2"):
        validate(dataclasses.replace(config, branches_per_base=2, perturbation="coverage"), hparams)
