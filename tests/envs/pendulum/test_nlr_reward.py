"""The NLR pendulum's terminal reward against an independent numpy computation
(docs/pendulum.md#reward)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax import envs
from tdpo_jax.envs.pendulum.nlr import NLRPendulumConfig, nlr_reward_terms

DT = 0.05
N = 201  # samples s_0..s_200 of a 200-step episode


def numpy_terms(s, dt, period, offset, std_target):
    """R_freq, R_offset, R_amp, peak frequency, mean, std of `s`, the way opt/nlrpendulum.py does
    it: a full np.fft.fft, the bins with fftfreq ≥ 0, P_k doubled for k ≥ 1."""
    n = len(s)
    freq = np.fft.fftfreq(n, dt)
    power = np.abs(np.fft.fft(s)) ** 2
    power, freq = power[freq >= 0], freq[freq >= 0]
    power[1:] *= 2.0
    ac, f_ac = power[1:], freq[1:]
    f_des = 1.0 / period
    bad = (f_ac <= f_des) | (f_ac >= 1.2 * f_des)
    r_freq = -0.1 * np.sum(ac[bad]) / (np.sum(ac) + 1e-6)
    mean = np.mean(s)
    std = np.sqrt(np.sum(ac)) / n
    x = std / std_target
    r_amp = -(np.clip(x - 1, 0, 10) + 1e-8 * np.clip(1 - x, 0, 1))
    return r_freq, -abs(mean - offset) / np.pi, r_amp, f_ac[np.argmax(ac)], mean, std


def sinusoid(bin_k, offset, std, phase=0.3):
    """offset + √2·std·sin(2π f_k t + φ) sampled at t = 0..200 (an exact DFT bin: no leakage)."""
    t = np.arange(N)
    return offset + math.sqrt(2.0) * std * np.sin(2 * np.pi * bin_k * t / N + phase)


def terms_of(signal, **config):
    return nlr_reward_terms(jnp.asarray(signal), DT, NLRPendulumConfig(**config))


def test_in_band_sinusoid_scores_as_predicted():
    with jax.enable_x64(True):
        # Bin 22 is 2.189 Hz, inside (2.0, 2.4) Hz; std 0.3 is 1.5x the 0.2 target.
        s = sinusoid(22, offset=0.7, std=0.3)
        terms = terms_of(s, T_des=0.5, theta_offset=math.pi / 6, amplitude_std_target=0.2)
        assert abs(float(terms.reward_freq)) < 1e-9
        np.testing.assert_allclose(terms.reward_offset, -(0.7 - math.pi / 6) / math.pi, rtol=1e-12)
        np.testing.assert_allclose(terms.reward_amp, -0.5, rtol=1e-12)
        np.testing.assert_allclose(terms.std, 0.3, rtol=1e-12)
        np.testing.assert_allclose(terms.mean, 0.7, rtol=1e-12)
        np.testing.assert_allclose(terms.peak_frequency, 22 / (N * DT), rtol=1e-12)


def test_out_of_band_sinusoid_loses_the_whole_frequency_reward():
    with jax.enable_x64(True):
        # Bin 10 is 0.995 Hz, below the band; std 0.1 is under the 0.2 target (only the 1e-8 tilt).
        s = sinusoid(10, offset=0.0, std=0.1)
        terms = terms_of(s, T_des=0.5, theta_offset=math.pi / 6, amplitude_std_target=0.2)
        np.testing.assert_allclose(terms.reward_freq, -0.1, rtol=1e-6)
        np.testing.assert_allclose(terms.reward_offset, -1.0 / 6.0, rtol=1e-12)
        np.testing.assert_allclose(terms.reward_amp, -0.5e-8, rtol=1e-9)


@pytest.mark.parametrize(
    "period, offset, std_target", [(0.5, math.pi / 2, 0.1), (0.6, math.pi / 6, 0.2),
                                   (0.4, math.pi / 4, 0.5)],
)  # fmt: skip
def test_random_signals_match_numpy(period, offset, std_target):
    rng = np.random.default_rng(0)
    with jax.enable_x64(True):
        for scale in (0.05, 0.3, 3.0):  # below, near and far above the std target (clip at 10)
            s = rng.normal(0.4, scale, N) + 0.2 * np.sin(np.arange(N) * 1.37)
            got = terms_of(s, T_des=period, theta_offset=offset, amplitude_std_target=std_target)
            want = numpy_terms(s, DT, period, offset, std_target)
            np.testing.assert_allclose(np.asarray(got), want, rtol=1e-10, atol=1e-14)
            np.testing.assert_allclose(got.std, np.std(s), rtol=1e-12)  # population std


@pytest.mark.parametrize(
    "period, band", [(0.5, range(21, 25)), (0.6, range(17, 21)), (0.4, range(26, 31))]
)
def test_band_is_open_at_both_edges(period, band):
    # One pure tone per bin k = 1..100: only the bins in docs/pendulum.md#variants escape the
    # penalty.
    with jax.enable_x64(True):
        tones = jnp.asarray(np.stack([sinusoid(k, 0.0, 0.2) for k in range(1, 101)]))
        config = NLRPendulumConfig(T_des=period)
        r_freq = jax.vmap(lambda s: nlr_reward_terms(s, DT, config).reward_freq)(tones)
        rewarded = [k for k, r in zip(range(1, 101), np.asarray(r_freq), strict=True) if r > -0.05]
        assert rewarded == list(band)


def test_band_edges_are_excluded_when_they_fall_on_a_bin():
    # 25 samples 0.04 s apart put bin k at exactly k Hz, and T_des = 0.2 s puts the band edges at
    # exactly f_des = 5 Hz and 1.2 f_des = 6 Hz: the open band (5, 6) then holds no bin at all.
    def r_freq(k, period):
        tone = jnp.asarray(np.cos(2 * np.pi * k * np.arange(25) / 25))
        return float(nlr_reward_terms(tone, 0.04, NLRPendulumConfig(T_des=period)).reward_freq)

    with jax.enable_x64(True):
        assert r_freq(5, 0.2) < -0.099 and r_freq(6, 0.2) < -0.099
        # Just inside the edges (band (4.98, 5.97) and (5.03, 6.03)) the same bins are rewarded.
        assert r_freq(5, 0.201) > -1e-9 and r_freq(6, 0.199) > -1e-9


def test_reward_scale_is_the_reference_r_coeff():
    gamma = 0.99
    c_r = 20 * (1 - gamma**200) / ((1 - gamma) * gamma**200)
    assert abs(c_r - 12927.637) < 1e-3
    assert abs(envs.make("pendulum_nlr_v1").terminal_reward_scale - 12927.637) < 1e-3


@pytest.mark.parametrize("name", ["pendulum_nlr", "pendulum_nlr_v1", "pendulum_nlr_v4"])
def test_env_terminal_reward_equals_numpy_terms_of_the_recorded_trajectory(name):
    with jax.enable_x64(True):
        env = envs.make(name)
        cfg = env.config
        t = np.arange(200) * DT
        # An open-loop swing near the band, with a stretch beyond the 80 N·m clip.
        commands = 3.0 + 15.0 * np.sin(2 * np.pi * 2.2 * t) + np.where(t < 0.1, 100.0, 0.0)
        state = env.reset(jax.random.PRNGKey(3))

        def step(state, command):
            state = env.step(state, command)
            return state, (state.pipeline_state.theta, state.reward, state.done, state.metrics)

        _, (theta, reward, done, metrics) = jax.lax.scan(
            step, state, jnp.asarray(commands)[:, None]
        )
        s = np.concatenate([[float(state.pipeline_state.theta)], np.asarray(theta)]) - np.pi
        want = numpy_terms(s, cfg.dt, cfg.T_des, cfg.theta_offset, cfg.amplitude_std_target)
        c_r = 20 * (1 - 0.99**200) / ((1 - 0.99) * 0.99**200)
        np.testing.assert_allclose(reward[-1], c_r * sum(want[:3]), rtol=1e-10)
        assert np.all(np.asarray(reward[:-1]) == 0.0)
        np.testing.assert_array_equal(done, np.arange(1, 201) == 200)
        got = [metrics[k][-1] for k in ("reward_freq", "reward_offset", "reward_amp")]
        np.testing.assert_allclose(got, want[:3], rtol=1e-10)
        np.testing.assert_allclose(metrics["peak_frequency"][-1], want[3], rtol=1e-12)
        np.testing.assert_allclose(metrics["std"][-1], np.std(s), rtol=1e-10)
        assert np.all(np.asarray(metrics["std"][:-1]) == 0.0)


def test_nlr_reset_hangs_down_and_records_the_first_sample():
    env = envs.make("pendulum_nlr_v1")
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(4), 1000))
    theta, theta_dot = states.pipeline_state.theta, states.pipeline_state.theta_dot
    assert jnp.all(jnp.abs(theta - math.pi) <= 0.1 + 1e-6) and jnp.all(jnp.abs(theta_dot) <= 0.02)
    assert float(jnp.std(theta)) > 0.05 and float(jnp.std(theta_dot)) > 0.01
    np.testing.assert_allclose(states.pipeline_state.signal[:, 0], theta - math.pi, atol=1e-6)
    assert jnp.all(states.pipeline_state.signal[:, 1:] == 0.0)


def test_variants_follow_the_table():
    table = {
        "pendulum_nlr": (0.5, math.pi / 2, 0.1),
        "pendulum_nlr_v1": (0.5, math.pi / 6, 0.2),
        "pendulum_nlr_v2": (0.6, math.pi / 6, 0.2),
        "pendulum_nlr_v3": (0.5, math.pi / 4, 0.2),
        "pendulum_nlr_v4": (0.4, math.pi / 6, 0.2),
        "pendulum_nlr_v5": (0.5, math.pi / 4, 0.5),
        "pendulum_nlr_v6": (0.5, math.pi / 3, 0.2),
        "pendulum_nlr_v7": (0.5, 5 * math.pi / 12, 0.2),
        "pendulum_nlr_v8": (0.5, math.pi / 2, math.pi / 6),
    }
    for name, want in table.items():
        cfg = envs.make(name).config
        got = (cfg.T_des, cfg.theta_offset, cfg.amplitude_std_target)
        np.testing.assert_allclose(got, want, rtol=1e-15, err_msg=name)
        assert (cfg.max_torque, cfg.dt, cfg.episode_length) == (80.0, 0.05, 200)
