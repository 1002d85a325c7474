"""The leg's per-step order (docs/leg.md#step-order-and-delays): torque delay, motor, observation
and reward delays.

One float64 episode of the 4 kHz leg (shortened to 40 steps) under two command sequences that differ
by one impulse is recorded once; the tests read the recording against
docs/leg.md#step-order-and-delays.
"""

import importlib.resources

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax import envs
from tdpo_jax.envs.leg.motor import MotorState, dyno_saturation, integrate_motor, motor_roots

STEPS, IMPULSE_AT = 40, 10
FIRST, BASE, IMPULSE = [1.0, -0.5], [0.3, 0.6], [3.0, -3.0]
TABLE = np.loadtxt(
    importlib.resources.files("tdpo_jax.envs.leg") / "leg_omega_noise.csv",
    delimiter=",",
    skiprows=1,
)


def commands(impulse: bool) -> np.ndarray:
    c = np.tile(BASE, (STEPS, 1))
    c[0] = FIRST
    if impulse:
        c[IMPULSE_AT] = IMPULSE
    return c


@pytest.fixture(scope="module", params=["fused", "mjx"])
def rec(request):
    """Recorded episode: reset state and [2, STEPS] stacked states (without / with impulse), for
    each physics backend (the timing is the env's, so both must give the same)."""
    with jax.enable_x64(True):
        env = envs.make("leg", episode_time=STEPS / 4000, physics=request.param)

        def run(key, cmds):
            def step(s, c):
                s = env.step(s, c)
                return s, s

            first = env.reset(key)
            return first, jax.lax.scan(step, first, cmds)[1]

        cmds = jnp.asarray(np.stack([commands(False), commands(True)]))
        first, states = jax.jit(jax.vmap(run, in_axes=(None, 0)))(jax.random.PRNGKey(3), cmds)
        yield jax.tree.map(np.asarray, (first, states))


def test_done_only_at_the_last_step(rec):
    _, states = rec
    expected = np.zeros(STEPS)
    expected[-1] = 1.0
    np.testing.assert_array_equal(states.done[0], expected)


def test_motor_target_is_the_command_four_steps_earlier_prefilled(rec, x64):
    _, states = rec
    sigma, beta = motor_roots(0.0014, 0.3)
    cmds = commands(True)
    state = MotorState(jnp.zeros(2), jnp.zeros(2))
    for k in range(STEPS):
        target = cmds[max(k - 4, 0)]  # d_k = c_{max(k−4, 0)}
        state = integrate_motor(state, jnp.asarray(target), 2.5e-4, sigma, beta)
        np.testing.assert_allclose(
            states.pipeline_state.motor.torque[1, k], state.torque, rtol=1e-13
        )


def test_applied_torque_is_the_saturated_motor_state_before_its_update(rec, x64):
    first, states = rec
    leg = states.pipeline_state
    y = np.concatenate([np.zeros((2, 1, 2)), leg.motor.torque[:, :-1]], axis=1)  # y_k
    qvel = np.concatenate([np.broadcast_to(first.pipeline_state.data.qvel[:, None], (2, 1, 3)),
                           leg.data.qvel[:, :-1]], axis=1)  # fmt: skip
    expected = dyno_saturation(jnp.asarray(y), jnp.abs(jnp.asarray(qvel[..., 1:])))
    applied = np.stack([states.metrics["torque_hip"], states.metrics["torque_knee"]], axis=-1)
    np.testing.assert_allclose(applied, expected, rtol=1e-13)
    np.testing.assert_array_equal(applied[:, 0], -0.248090029)  # y_0 = 0 counts as positive


def test_an_impulse_reaches_the_torque_at_k_plus_5_and_the_agent_at_k_plus_9(rec):
    _, states = rec
    applied = states.metrics["torque_hip"]
    changed = np.nonzero(applied[0] != applied[1])[0]
    # 4 steps of torque delay, then the motor state moves one step later than its target
    assert changed[0] == IMPULSE_AT + 5
    # u_15 acts on s_15 → s_16; o(s_16) and r(s_16) (τ = u_15) come back 4 steps later
    for signal in (states.obs, states.reward):
        diff = np.nonzero(np.any((signal[0] != signal[1]).reshape(STEPS, -1), axis=1))[0]
        assert diff[0] == IMPULSE_AT + 9


def test_observation_is_the_state_four_steps_earlier(rec):
    first, states = rec
    fresh = states.pipeline_state.obs_now  # o(s_{k+1}) after step k
    for k in range(STEPS):
        expected = first.obs[0] if k <= 3 else fresh[0, k - 4]  # o(s_{k−3})
        np.testing.assert_array_equal(states.obs[0, k], expected)


def hand_reward(qpos: np.ndarray, obs: np.ndarray, tau: np.ndarray, tau_old: np.ndarray) -> float:
    """The dense reward (docs/leg.md#dense-reward) from the inferred kinematics (hip = (0, z), links
    of 0.14 m)."""
    z, th, tk = qpos
    knee = np.array([0.0, z]) + 0.14 * np.array([np.cos(th), np.sin(th)])
    foot = knee + 0.14 * np.array([np.cos(th + tk), np.sin(th + tk)])
    omega = obs[2:]
    violated = (
        np.any(np.abs(omega) > 100) or not -3.92699 < obs[0] < 1.57080
        or not -2.70526 < obs[1] < -0.61087 or z < 0.05 or knee[1] < 0.02
    )  # fmt: skip
    if violated:
        return -100.0
    return (
        -2000 * np.sum((tau - tau_old) ** 2) - 1000 * foot[0] ** 2
        - 100 * ((z - foot[1]) - 0.1) ** 2 - 1e-4 * np.sum(tau**2) - 0.1 * np.sum(omega**2)
    )  # fmt: skip


def test_reward_is_r_of_the_state_three_steps_earlier_with_previous_torques(rec):
    first, states = rec
    leg = states.pipeline_state
    qpos = np.concatenate([first.pipeline_state.data.qpos[:1], leg.data.qpos[0]])  # s_0 … s_T
    obs = np.concatenate([first.obs[:1], leg.obs_now[0]])  # o(s_0) … o(s_T)
    applied = np.stack([states.metrics["torque_hip"][0], states.metrics["torque_knee"][0]], -1)
    applied = np.concatenate([np.zeros((2, 2)), applied])  # u_{−2}, u_{−1} = 0 at reset
    r = [hand_reward(qpos[j], obs[j], applied[j + 1], applied[j]) for j in range(STEPS)]
    for k in range(STEPS):
        assert states.reward[0, k] == pytest.approx(r[max(k - 3, 0)], rel=1e-9, abs=1e-9)
    assert len(set(np.round(r, 6))) > 10  # the check is not vacuous


def test_velocity_noise_rows_follow_the_noise_index(rec):
    first, states = rec
    leg, idx = states.pipeline_state, int(first.pipeline_state.noise_index[0])
    assert 0 <= idx < 400
    omega = leg.data.qvel[0, :, 1:]  # true ω(s_{k+1})
    scale = np.minimum(1.0, np.abs(omega))
    for k in range(STEPS):
        np.testing.assert_allclose(
            leg.obs_now[0, k, 2:], omega[k] + scale[k] * TABLE[(idx + k) % 401], rtol=1e-14
        )
    assert np.any(np.abs(omega) > 1e-3)  # the noise is actually exercised


def test_reset_observation_uses_row_index_minus_one_wrapping_to_the_last(x64):
    env = envs.make("leg", noise_index_range=(0, 1), omega_hip_init=(2.0, 2.0),
                    omega_knee_init=(-0.5, -0.5))  # fmt: skip
    first = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert int(first.pipeline_state.noise_index) == 0
    expected = np.array([2.0, -0.5]) + np.array([1.0, 0.5]) * TABLE[400]
    np.testing.assert_allclose(first.obs[2:], expected, rtol=1e-14)
