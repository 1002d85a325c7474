"""Non-finite values never reach the policy: rejected updates, flags, the K-in-a-row error."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support.settings import SMALL
from support.toy_envs import SmoothOscillator

from tdpo_jax import guard
from tdpo_jax.config import HParams, for_env
from tdpo_jax.iteration import init_train_state, make_iteration
from tdpo_jax.train import NonFiniteError, fit


class NaNOscillator(SmoothOscillator):
    """SmoothOscillator whose reward (or observation) is NaN from initial states with q₀ > cut:
    cut = −2 poisons every episode, cut = 0.6 about one in five."""

    def __init__(self, cut: float, where: str = "reward"):
        super().__init__(horizon=8, fixed_init=False)
        self.cut, self.where = cut, where

    def step(self, state, action):
        state = super().step(state, action)
        poisoned = state.info.get("poisoned", jnp.zeros((), bool))
        if self.where == "reward":
            return state.replace(reward=jnp.where(poisoned, jnp.nan, state.reward))
        return state.replace(obs=jnp.where(poisoned, jnp.nan, state.obs))

    def reset(self, rng):
        state = super().reset(rng)
        return state.replace(info={"poisoned": state.obs[0] > self.cut})


def test_every_episode_nan_rejects_every_update_and_stops_after_k():
    env = NaNOscillator(cut=-2.0)
    config, hparams = for_env(env, **SMALL)
    initial = init_train_state(env, config, jax.random.PRNGKey(0), hparams)
    lines = []
    with pytest.raises(NonFiniteError, match="3 consecutive iterations") as info:
        fit(env, config, hparams, jax.random.PRNGKey(0), 10, chunk_size=1,
            max_consecutive_rejections=3, log=lines.append)  # fmt: skip
    assert "the sample batch" in str(info.value)
    reached = info.value.train_state
    assert int(reached.iteration) == 3
    chex.assert_trees_all_equal(reached.params, initial.params)  # never moved
    chex.assert_trees_all_equal(reached.explorer, initial.explorer)  # σ and Adam unchanged
    rows = info.value.rows
    assert [r["rejected"] for r in rows] == [True, True, True]
    assert [r["consecutive_rejections"] for r in rows] == [1, 2, 3]
    assert all(r["nonfinite_mask"] & guard.NONFINITE_SAMPLE for r in rows)
    assert sum("REJECTED" in line for line in lines) == 3


def test_nan_observations_are_caught_too():
    env = NaNOscillator(cut=-2.0, where="obs")
    config, hparams = for_env(env, **SMALL)
    with pytest.raises(NonFiniteError, match="2 consecutive"):
        fit(env, config, hparams, jax.random.PRNGKey(0), 5, chunk_size=1,
            max_consecutive_rejections=2, log=lambda _: None)  # fmt: skip


def test_occasional_nan_is_rejected_and_the_policy_stays_finite():
    env = NaNOscillator(cut=0.6)  # about one initial state in five is poisoned
    config, hparams = for_env(env, **SMALL)
    state, rows = fit(env, config, hparams, jax.random.PRNGKey(0), 6, chunk_size=6,
                      max_consecutive_rejections=6, log=lambda _: None)  # fmt: skip
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(state))
    rejected = [r for r in rows if r["rejected"]]
    assert 0 < len(rejected) < len(rows)  # some rejected, some applied
    assert all(r["nonfinite_mask"] & (guard.NONFINITE_SAMPLE | guard.NONFINITE_SEARCH)
               for r in rejected)  # fmt: skip
    assert all(r["consecutive_rejections"] == 0 for r in rows if not r["rejected"])


def test_non_finite_setting_past_validation_is_rejected_in_the_iteration():
    """cg_damping = inf cannot get past `for_env`/`fit`; a hand-built HParams straight into the
    iteration still cannot move the policy."""
    env = SmoothOscillator(horizon=8, fixed_init=False)
    config, hparams = for_env(env, **SMALL)
    bad = HParams(*(jnp.asarray(h) for h in hparams._replace(cg_damping=float("inf"))))
    state = init_train_state(env, config, jax.random.PRNGKey(0), bad)
    new_state, metrics = jax.jit(make_iteration(env, config))(state, bad)
    assert bool(metrics.rejected)
    assert int(metrics.nonfinite_mask) & guard.NONFINITE_DIRECTION
    chex.assert_trees_all_equal(new_state.params, state.params)
    assert int(new_state.consecutive_rejections) == 1
    assert int(new_state.iteration) == 1  # the iteration still counts, its steps too


def test_mask_names_its_groups():
    mask = guard.nonfinite_mask(
        sample=jnp.ones(3), direction=jnp.array([1.0, jnp.inf]), search=None, update=jnp.ones(2)
    )
    assert int(mask) == guard.NONFINITE_DIRECTION
    assert guard.describe(int(mask)) == "the CG solution or step"
    assert guard.describe(0) == "none"
    kept = guard.keep_if_finite(mask, jnp.zeros(2), jnp.ones(2))
    np.testing.assert_array_equal(kept, jnp.zeros(2))
