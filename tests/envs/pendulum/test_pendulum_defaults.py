"""The stand-up pendulum's TDPO defaults learn where the reference-scaled ones stall (issue 9), and
a delayed pendulum's DeVine perturbation reaches the dynamics exactly d steps later."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax import envs
from tdpo_jax.config import HParams, for_env
from tdpo_jax.evaluate import env_metric, evaluate_policy
from tdpo_jax.policy import apply_policy, init_policy
from tdpo_jax.rollout import rollout
from tdpo_jax.train import make_train

# Before issue 9: Table 3's γ 0.99 for training, C.9's C₂ = 125, the reference's 24 states.
OLD_DEFAULTS = dict(discount=0.99, wasserstein_coef=125.0, line_search_states=24)
ITERATIONS = 40
SEEDS = (0, 1)
# Measured on the dev CPU (experiments/results/pendulum_tdpo_cpu.json, runs val_new / val_old):
# after 40 iterations the new defaults score −1.26 to −3.99 over 8 seeds, the old ones ≈ −4.7;
# both start at −5.59. Whether a given seed has swung up by iteration 40 moves with the float
# rounding of the installed jax (seeds 0 and 1 gave −1.28 and −1.28 at commit ab045b2, −3.31 and
# −1.37 with jax 0.10.2 on 2026-12-17), so the test asks for the mean margin and for one seed
# that swings up and balances. A new default that does not learn, or an old one that learns as
# fast, fails.
MARGIN = 1.5


def final_payoffs(env, **settings) -> np.ndarray:
    """The env-metric payoff (64 fixed states) of each seed's policy after ITERATIONS."""
    config, hparams = for_env(env, **settings)
    lanes = HParams(*(jnp.full((len(SEEDS),), h) for h in hparams))
    keys = jnp.stack([jax.random.PRNGKey(s) for s in SEEDS])
    state, _ = jax.jit(jax.vmap(make_train(env, config, ITERATIONS)))(keys, lanes)
    horizon, discount = env_metric(env)
    payoffs = []
    for lane in range(len(SEEDS)):
        params = jax.tree.map(lambda x, i=lane: x[i], state.params)
        stats = evaluate_policy(env, params, jax.random.PRNGKey(0), 64, horizon, discount)
        payoffs.append(stats["normalized_discounted_payoff"])
    return np.array(payoffs)


def test_new_stand_up_defaults_learn_beyond_the_old_ones_in_the_same_iterations():
    env = envs.make("pendulum")
    new = final_payoffs(env)
    old = final_payoffs(env, **OLD_DEFAULTS)
    assert np.all(np.isfinite(new)) and np.all(np.isfinite(old))
    assert new.mean() - old.mean() > MARGIN, (new, old)
    assert new.max() > -2.0, new  # a seed swings up and balances (hanging still is −5.6)


def test_delayed_perturbation_changes_the_torque_d_steps_later_and_delta_is_the_command():
    with jax.enable_x64(True):
        delay, branch, window = 3, 7, 2
        env = envs.make(f"pendulum_delay_{delay}")
        params = jax.tree.map(lambda x: 30.0 * x, init_policy(jax.random.PRNGKey(0), 3, 1, (8,)))
        key, offset = jax.random.PRNGKey(1), jnp.array([0.4])
        common = dict(horizon=20, discount=0.95, branch_time=branch, window=window)
        base = rollout(env, params, key, **common)
        pert = rollout(env, params, key, offset=offset, **common)
        # δ = the recorded action difference = the command offset, on every window step: the
        # observations do not change before the delayed torque acts, so μ(o) is unchanged too.
        np.testing.assert_allclose(pert.window_actions - base.window_actions, [[0.4], [0.4]])
        np.testing.assert_array_equal(pert.window_obs, base.window_obs)
        # The applied torque differs first at t_b + d, the observation one step after that.
        base_torque, base_obs = perturbed_trace(env, params, key, 0.0, branch, window)
        pert_torque, pert_obs = perturbed_trace(env, params, key, 0.4, branch, window)
        torque_changed = np.flatnonzero(np.abs(pert_torque - base_torque) > 0)
        obs_changed = np.flatnonzero(np.any(np.abs(pert_obs - base_obs) > 0, axis=1))
        assert torque_changed[0] == branch + delay
        assert obs_changed[0] == branch + delay  # obs[t] is the observation after step t


def perturbed_trace(env, params, key, offset, branch, window, horizon=20):
    """(applied torque [T], observation after each step [T, 3]) with the DeVine offset."""

    def step(state, t):
        in_window = (t >= branch) & (t < branch + window)
        action = apply_policy(params, state.obs) + jnp.where(in_window, offset, 0.0)
        state = env.step(state, action)
        return state, (state.metrics["applied_torque"], state.obs)

    _, (torque, obs) = jax.lax.scan(step, env.reset(key), jnp.arange(horizon))
    return np.asarray(torque), np.asarray(obs)


@pytest.mark.parametrize(
    "name, discount, window",
    [("pendulum", 0.95, 1), ("pendulum_5x", 0.99, 5), ("pendulum_25x", 0.998, 25),
     ("pendulum_delay_2", 0.95, 1), ("pendulum_delay_3", 0.9, 4), ("pendulum_delay_5", 0.9, 6),
     ("pendulum_nonlocal_20", 0.95, 1), ("pendulum_nonlocal_200", 0.99, 1)],
)  # fmt: skip
def test_stand_up_training_discount_and_window_follow_the_documented_rules(name, discount, window):
    defaults = envs.make(name).tdpo_defaults
    assert defaults["discount"] == pytest.approx(discount, abs=1e-12)
    assert defaults["window"] == window
    assert defaults["wasserstein_coef"] == 12.5 and defaults["line_search_states"] == 8
    # The NLR pendulum keeps the family's C.9 defaults and trains at its metric's γ.
    nlr = envs.make("pendulum_nlr_v1").tdpo_defaults
    assert nlr["discount"] == nlr["payoff_discount"] == 0.99 and "line_search_states" not in nlr
