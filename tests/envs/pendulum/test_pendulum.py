"""The stand-up pendulum family against hand-written numpy physics, and its E4-E6 options."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import training

from tdpo_jax import envs


def numpy_gym_step(theta, theta_dot, u, *, max_torque, dt=0.05, g=10.0, max_speed=8.0):
    """gym 0.15.3 Pendulum-v0.step (m = l = 1), written out from
    docs/pendulum.md#stand-up-pendulum."""
    u = np.clip(u, -max_torque, max_torque)
    wrapped = ((theta + np.pi) % (2 * np.pi)) - np.pi
    cost = wrapped**2 + 0.1 * theta_dot**2 + 0.001 * u**2
    new_theta_dot = theta_dot + (-3 * g / 2 * np.sin(theta + np.pi) + 3.0 * u) * dt
    new_theta = theta + new_theta_dot * dt
    new_theta_dot = np.clip(new_theta_dot, -max_speed, max_speed)
    obs = np.array([np.cos(new_theta), np.sin(new_theta), new_theta_dot])
    return new_theta, new_theta_dot, obs, -cost


def run_open_loop(env, key, commands):
    """Steps `env` from reset(key) through `commands` [T, 1]; returns the stacked states."""

    def step(state, command):
        state = env.step(state, command)
        return state, state

    return jax.lax.scan(step, env.reset(key), commands)[1]


# (θ, θ̇, u): plain; a wrap beyond π with a clipped torque; θ̇ leaving +8 and −8 (θ must move
# with the unclipped θ̇); a negative wrap.
STATES = [
    (0.3, -0.5, 1.2),
    (3.5, 2.0, 5.0),
    (1.5, 7.5, 2.0),
    (-1.5, -7.5, -2.5),
    (-4.0, -7.5, -3.0),
]


@pytest.mark.parametrize("name, max_torque", [("pendulum", 2.0), ("pendulum_nlr_v1", 80.0)])
@pytest.mark.parametrize("theta, theta_dot, u", STATES)
def test_one_step_matches_numpy_gym(name, max_torque, theta, theta_dot, u):
    with jax.enable_x64(True):
        env = envs.make(name)
        state = env.reset(jax.random.PRNGKey(0))
        physics = state.pipeline_state._replace(
            theta=jnp.asarray(theta), theta_dot=jnp.asarray(theta_dot)
        )
        new = env.step(state.replace(pipeline_state=physics), jnp.array([u]))
        want_theta, want_theta_dot, want_obs, want_reward = numpy_gym_step(
            theta, theta_dot, u, max_torque=max_torque
        )
        np.testing.assert_allclose(new.pipeline_state.theta, want_theta, rtol=1e-14)
        np.testing.assert_allclose(new.pipeline_state.theta_dot, want_theta_dot, rtol=1e-14)
        np.testing.assert_allclose(new.obs, want_obs, rtol=1e-13, atol=1e-15)
        if name == "pendulum":  # the NLR pendulum pays nothing before its last step
            np.testing.assert_allclose(new.reward, want_reward, rtol=1e-14)
        assert new.obs.dtype == jnp.float64


def test_reset_draws_gym_ranges_from_the_key():
    env = envs.make("pendulum")
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), 2000))
    theta, theta_dot = states.pipeline_state.theta, states.pipeline_state.theta_dot
    assert jnp.all(jnp.abs(theta) <= math.pi) and jnp.all(jnp.abs(theta_dot) <= 1.0)
    # Uniform over the whole range, not a narrower or shifted one.
    assert theta.min() < -3.0 and theta.max() > 3.0 and abs(float(theta.mean())) < 0.15
    assert theta_dot.min() < -0.95 and theta_dot.max() > 0.95
    np.testing.assert_array_equal(states.obs[:, 0], jnp.cos(theta))
    again = env.reset(jax.random.split(jax.random.PRNGKey(1), 2000)[7])
    assert float(again.pipeline_state.theta) == float(theta[7])


@pytest.mark.parametrize("delay", [0, 1, 3, 5])
def test_delay_shifts_an_impulse_by_exactly_d_steps(delay):
    env = envs.make("pendulum", action_delay=delay)
    commands = jnp.zeros((20, 1)).at[4, 0].set(1.5)
    applied = run_open_loop(env, jax.random.PRNGKey(2), commands).metrics["applied_torque"]
    want = np.zeros(20)
    want[4 + delay] = 1.5
    np.testing.assert_array_equal(applied, want)


def test_delay_equals_the_undelayed_env_fed_the_shifted_commands():
    with jax.enable_x64(True):
        commands = jax.random.uniform(jax.random.PRNGKey(3), (60, 1), minval=-3.0, maxval=3.0)
        key = jax.random.PRNGKey(4)
        delayed = run_open_loop(envs.make("pendulum_delay_3"), key, commands)
        # Zeros fill the queue at reset, so the first 3 applied torques are 0.
        shifted = jnp.concatenate([jnp.zeros((3, 1)), commands[:-3]])
        plain = run_open_loop(envs.make("pendulum"), key, shifted)
        # Equal up to rounding: XLA may fuse the two programs' arithmetic differently.
        np.testing.assert_allclose(delayed.obs, plain.obs, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(delayed.reward, plain.reward, rtol=1e-12)


@pytest.mark.parametrize("every", [2, 20, 200, 7])
def test_nonlocal_payments_are_held_back_sums(every):
    with jax.enable_x64(True):
        commands = jax.random.uniform(jax.random.PRNGKey(5), (200, 1), minval=-2.0, maxval=2.0)
        key = jax.random.PRNGKey(6)
        local = run_open_loop(envs.make("pendulum"), key, commands).reward
        steps = np.arange(1, 201)
        paid_steps = (steps % every == 0) | (steps == 200)  # 7 does not divide 200
        block = np.cumsum(paid_steps) - paid_steps  # payments made before step t

        # ρ = 1: each payment is the plain sum of the rewards since the previous one.
        plain = run_open_loop(
            envs.make("pendulum", reward_every=every, payment_discount=1.0), key, commands
        )
        assert np.all(np.asarray(plain.reward)[~paid_steps] == 0.0)
        want = np.bincount(block, weights=np.asarray(local))
        np.testing.assert_allclose(np.asarray(plain.reward)[paid_steps], want, rtol=1e-12)
        np.testing.assert_array_equal(plain.metrics["stand_up_reward"], local)

        # ρ = γ = 0.99 (the registered variants): discounted payoffs agree up to the factor 1/γ.
        compounded = run_open_loop(envs.make("pendulum", reward_every=every), key, commands)
        assert np.all(np.asarray(compounded.reward)[~paid_steps] == 0.0)
        weights = 0.99 ** np.arange(200)
        np.testing.assert_allclose(
            weights @ np.asarray(compounded.reward), weights @ np.asarray(local) / 0.99, rtol=1e-12
        )


@pytest.mark.parametrize(
    "name, dt, length, discount",
    [("pendulum", 0.05, 200, 0.99), ("pendulum_5x", 0.01, 1000, 0.998),
     ("pendulum_25x", 0.002, 5000, 0.9996)],
)  # fmt: skip
def test_soft_horizon_variants_follow_table_3(name, dt, length, discount):
    env = envs.make(name)
    assert (env.config.dt, env.config.episode_length) == (dt, length)
    assert env.tdpo_defaults["horizon"] == length
    # Table 3's γ is the payoff metric's; TDPO trains with a 1 s horizon, 1 − dt/1 s (issue 9).
    assert env.tdpo_defaults["payoff_discount"] == pytest.approx(discount)
    assert env.tdpo_defaults["discount"] == pytest.approx(1.0 - dt)
    done = run_open_loop(env, jax.random.PRNGKey(7), jnp.zeros((length + 1, 1))).done
    assert float(done[length - 2]) == 0.0 and float(done[length - 1]) == 1.0


def test_variants_registered_with_their_options():
    for k in (2, 20, 200):
        assert envs.make(f"pendulum_nonlocal_{k}").config.reward_every == k
    for d in range(1, 6):
        assert envs.make(f"pendulum_delay_{d}").config.action_delay == d
    with pytest.raises(ValueError, match="reward_every"):
        envs.make("pendulum", reward_every=0)


@pytest.mark.parametrize("name", ["pendulum_nonlocal_20", "pendulum_delay_2", "pendulum_nlr_v1"])
def test_brax_training_wrappers_run_and_auto_reset(name):
    env = envs.make(name)
    horizon = env.tdpo_defaults["horizon"]
    wrapped = training.wrap(env, episode_length=horizon)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(8), 3))
    step = jax.jit(wrapped.step)
    action = jnp.full((3, env.action_size), 0.5)
    for t in range(horizon + 1):
        state = step(state, action)
        assert state.obs.shape == (3, env.observation_size)
        if t == horizon - 1:
            assert jnp.all(state.done == 1.0)
            total = state.info["episode_metrics"]["sum_reward"]
    # The next step starts a fresh episode: the env's own step counter restarted.
    assert jnp.all(state.done == 0.0) and jnp.all(state.pipeline_state.step == 1)
    assert jnp.all(jnp.isfinite(total)) and jnp.all(total != 0.0)
