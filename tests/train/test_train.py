"""The jitted iteration and sweeps: traces once, seeds differ, bit-for-bit reproducible, vmaps."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support.settings import SMALL
from support.toy_envs import SmoothOscillator

from tdpo_jax import counter
from tdpo_jax.config import for_env
from tdpo_jax.iteration import init_train_state, steps_per_iteration
from tdpo_jax.scoring import Scoring
from tdpo_jax.train import (
    fit,
    iterations_for_budget,
    make_chunk,
    make_counted_chunk,
    make_train,
)


class CountingEnv(SmoothOscillator):
    """Counts how often `step` is traced (a Python side effect runs only while tracing)."""

    traces = 0

    def step(self, state, action):
        CountingEnv.traces += 1
        return super().step(state, action)


def test_jitted_chunk_traces_once_across_chunks():
    env = CountingEnv(horizon=10, fixed_init=False)
    config, hparams = for_env(env, **SMALL)
    chunk = jax.jit(make_chunk(env, config, 2))
    hparams = jax.tree.map(jnp.asarray, hparams)
    state = init_train_state(env, config, jax.random.PRNGKey(0), hparams)
    state, _ = chunk(state, hparams)
    traced = CountingEnv.traces
    assert traced > 0
    for _ in range(3):
        state, _ = chunk(state, hparams)
    assert CountingEnv.traces == traced
    assert int(state.iteration) == 8


def test_fit_compiles_one_chunk_and_counts_steps(tmp_path):
    env = SmoothOscillator(horizon=10, fixed_init=False)
    config, hparams = for_env(env, **SMALL)
    lines = []
    state, rows = fit(
        env,
        config,
        hparams,
        jax.random.PRNGKey(0),
        6,
        chunk_size=2,
        metrics_path=tmp_path / "m.jsonl",
        log=lines.append,
    )
    assert sum("compiled" in line for line in lines) == 1
    assert [row["iteration"] for row in rows] == [1, 2, 3, 4, 5, 6]
    per_iteration = steps_per_iteration(config, env.action_size)
    assert per_iteration == (2 * 4 + 9 * 2) * 10  # SMALL: N = 4 pairs, 2 line-search states
    assert counter.to_int(state.env_steps) == 6 * per_iteration
    assert counter.to_int(state.counted_steps) == 6 * 4 * 10
    assert len((tmp_path / "m.jsonl").read_text().splitlines()) == 6


def test_a_counted_chunk_runs_make_chunks_iterations_on_one_program_for_every_size():
    env = SmoothOscillator(horizon=10, fixed_init=False)
    config, hparams = for_env(env, **SMALL)
    hparams = jax.tree.map(jnp.asarray, hparams)
    start = init_train_state(env, config, jax.random.PRNGKey(1), hparams)
    scanned_state, scanned = jax.jit(make_chunk(env, config, 3))(start, hparams)
    counted = jax.jit(make_counted_chunk(env, config, 5))
    state, rows = counted(start, hparams, np.int32(3))
    assert int(state.iteration) == 3
    chex.assert_trees_all_equal(state, scanned_state)  # the same bits as the scan's
    chex.assert_trees_all_equal(jax.tree.map(lambda x: x[:3], rows), scanned)
    assert all(not np.any(x[3:]) for x in jax.tree.leaves(rows))  # the rows not run: zeros
    state, _ = counted(state, hparams, np.int32(2))  # another size, the same executable
    assert int(state.iteration) == 5 and counted._cache_size() == 1
    lines = []
    _, fitted = fit(env, config, hparams, jax.random.PRNGKey(1), 7, chunk_size=3,
                    log=lines.append)  # fmt: skip
    assert [row["iteration"] for row in fitted] == list(range(1, 8))  # chunks of 3, 3 and 1
    assert sum("compiled" in line for line in lines) == 1


def test_counter_is_64_bit():
    c = counter.add(counter.zero_counter(), 2**32 - 5)
    c = counter.add(c, 10)
    assert counter.to_int(c) == 2**32 + 5
    c = jax.jit(lambda c: counter.add(counter.add(c, 2**31), 2**31))(c)
    assert counter.to_int(c) == 2**33 + 5
    with pytest.raises(ValueError, match="amount"):
        counter.add(c, 2**32)


def run(keys, hparams, env, config, iterations=3):
    return jax.jit(jax.vmap(make_train(env, config, iterations)))(keys, hparams)


def test_seeds_differ_and_same_seed_reproduces_bit_for_bit():
    env = SmoothOscillator(horizon=12, fixed_init=False)
    config, hparams = for_env(env, **SMALL)
    batched = jax.tree.map(lambda h: jnp.full((2,), h, jnp.float32), hparams)
    keys = jnp.stack([jax.random.PRNGKey(1), jax.random.PRNGKey(2)])
    _, first = run(keys, batched, env, config)
    _, again = run(keys, batched, env, config)
    for a, b in zip(jax.tree.leaves(first), jax.tree.leaves(again), strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first.normalized_payoff[0], first.normalized_payoff[1])


def test_hyperparameter_sweep_in_one_program_matches_single_runs():
    env = SmoothOscillator(horizon=12, fixed_init=False)
    config, hparams = for_env(env, **SMALL)
    coefs = jnp.array([0.5, 0.5, 5.0, 5.0])
    batched = jax.tree.map(lambda h: jnp.full((4,), h, jnp.float32), hparams)
    batched = batched._replace(wasserstein_coef=coefs)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in (0, 1, 0, 1)])
    _, metrics = run(keys, batched, env, config)
    # Same seed, different C₂ ⇒ different steps; each lane equals its run on its own.
    assert not np.allclose(metrics.max_step_scale[0], metrics.max_step_scale[2])
    _, single = jax.jit(make_train(env, config, 3))(keys[2], hparams._replace(wasserstein_coef=5.0))
    np.testing.assert_allclose(metrics.normalized_payoff[2], single.normalized_payoff, rtol=1e-5)
    np.testing.assert_allclose(metrics.max_step_scale[2], single.max_step_scale, rtol=1e-4)


def test_trains_a_stock_brax_env():
    """Any Brax Env trains, not only ours: Brax's own `fast` test env, no tdpo_defaults."""
    import brax.envs

    env = brax.envs.get_environment("fast")
    assert not hasattr(env, "tdpo_defaults")
    config, hparams = for_env(env, horizon=20, **SMALL)
    state, rows = fit(env, config, hparams, jax.random.PRNGKey(0), 2, log=lambda _: None)
    assert [row["iteration"] for row in rows] == [1, 2]
    assert all(np.isfinite(row["normalized_payoff"]) for row in rows)
    assert counter.to_int(state.env_steps) == 2 * steps_per_iteration(config, env.action_size)


def test_shared_base_training_counts_its_rollouts(tmp_path):
    """K = 2 branches per base: N + N/2 sampling rollouts per iteration, N/2 counted bases."""
    env = SmoothOscillator(horizon=10, fixed_init=False)
    config, hparams = for_env(env, branches_per_base=2, **SMALL)
    state, rows = fit(env, config, hparams, jax.random.PRNGKey(0), 2, log=lambda _: None)
    assert steps_per_iteration(config, env.action_size) == (4 + 2 + 9 * 2) * 10
    assert counter.to_int(state.env_steps) == 2 * steps_per_iteration(config, env.action_size)
    assert counter.to_int(state.counted_steps) == 2 * 2 * 10
    assert all(np.isfinite(row["normalized_payoff"]) for row in rows)


def test_fit_under_x64_compiles_its_chunk_in_float64():
    # fit compiles in a thread; jax.enable_x64 is thread-local, so the thread must inherit it
    # (it once traced in float32 and the scan carry's dtypes clashed).
    env = SmoothOscillator(horizon=10, fixed_init=False)
    with jax.enable_x64(True):
        config, hparams = for_env(env, **SMALL)
        hparams = type(hparams)(*(jnp.asarray(h, jnp.float64) for h in hparams))
        state, _ = fit(env, config, hparams, jax.random.PRNGKey(0), 2, log=lambda _: None)
        assert all(x.dtype == jnp.float64 for x in jax.tree.leaves(state.params))
        assert state.explorer.log_std.dtype == jnp.float64


def test_one_budget_rule_rounds_up_to_whole_iterations_for_train_and_compare():
    env = SmoothOscillator(horizon=10, fixed_init=False)
    config, _ = for_env(env, **SMALL)
    per = steps_per_iteration(config, env.action_size)
    budgets = (1, per - 1, per, per + 1, 3 * per)
    assert [iterations_for_budget(env, config, n) for n in budgets] == [1, 1, 1, 2, 3]
    with pytest.raises(ValueError, match="must be ≥ 1"):
        iterations_for_budget(env, config, 0)
    # compare's TDPO spends its env-step budget by the same rule (it rounded down once)
    from tdpo_jax.baselines.tdpo_method import train_tdpo

    scoring = Scoring(horizon=10, discount=0.95, episodes=2)
    (run,) = train_tdpo(env, [0], 2 * per + 1, scoring, SMALL, 1, lambda _: None)
    assert run.settings["iterations"] == 3 and run.env_steps == 3 * per
