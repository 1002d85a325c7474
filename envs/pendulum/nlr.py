"""The non-locally-rewarded swinging pendulum ("NLRPendulum"; experiment E1;
docs/pendulum.md#swinging-pendulum-with-a-non-local-reward).

The gym pendulum with an 80 N·m motor starts hanging down and must swing about an offset angle
at a target frequency and size. The reward is 0 until the last step, where it scores the whole
angle signal s_t = θ_t − π (t = 0..T, initial state included, θ unwrapped) in the frequency
domain (code_cgym opt/nlrpendulum.py:get_reward; C++ twin src/pendulum/SimIF.cpp NLRRewardGiver).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State

from tdpo_jax.envs.base import LaneModel
from tdpo_jax.envs.pendulum.dynamics import clip_torque, euler_step, observe, uniform_initial_state
from tdpo_jax.envs.pendulum.env import COMMON_RANGES, PendulumFamily
from tdpo_jax.envs.validation import POSITIVE

# The terminal reward is C_R·R with C_R = PER_STEP_SCALE·(1−γ^T)/((1−γ)γ^T): after discounting it
# is worth a per-step reward of 20·R over the whole episode (reference: r_coeff).
PER_STEP_SCALE = 20.0


@dataclasses.dataclass(frozen=True)
class NLRPendulumConfig:
    """Settings of the NLR pendulum (reference names in brackets). Changing them recompiles."""

    dt: float = 0.05
    """Control and integration step, s [dt]."""
    episode_length: int = 200
    """Steps per episode T; the reward is paid and done = 1 on the last one [max_ep_len]."""
    max_torque: float = 80.0
    """Torque clip, N·m [max_torque]."""
    max_speed: float = 8.0
    """Angular-velocity clip, rad/s [max_speed]."""
    g: float = 10.0
    """Gravity, m/s² [g]."""
    m: float = 1.0
    """Rod mass, kg [m]."""
    l: float = 1.0
    """Rod length, m [l]."""
    init_angle: float = 0.1
    """Reset draws θ ~ U[π − init_angle, π + init_angle], rad (hanging down)."""
    init_speed: float = 0.02
    """Reset draws θ̇ ~ U[−init_speed, init_speed], rad/s."""
    T_des: float = 0.5
    """Target swing period, s; the rewarded band is f ∈ (1/T_des, 1.2/T_des) [des_T]."""
    theta_offset: float = math.pi / 2
    """Target mean of s = θ − π, rad [des_th]."""
    amplitude_std_target: float = 0.1
    """Target standard deviation (RMS about the mean) of s, rad [des_amp]."""
    discount: float = 0.99
    """γ that sets C_R (the reference hard-codes 0.99) and tdpo_defaults['discount']."""

    RANGES: ClassVar[dict[str, tuple[Any, str]]] = {
        **COMMON_RANGES,
        "episode_length": (lambda v: v >= 2, "an integer ≥ 2 (the reward is a spectrum)"),
        "T_des": POSITIVE,
        "amplitude_std_target": POSITIVE,
    }


class NLRPendulumState(NamedTuple):
    """Physics and bookkeeping of one episode (Brax `State.pipeline_state`)."""

    theta: jax.Array  # []  rad, not wrapped; π is hanging down
    theta_dot: jax.Array  # []  rad/s
    step: jax.Array  # []  int32, steps taken since reset
    signal: jax.Array  # [T+1]  s_t = θ_t − π for t ≤ step, 0 beyond [th_mem − π]


class NLRRewardTerms(NamedTuple):
    """The unscaled reward terms of one signal and the statistics behind them."""

    reward_freq: jax.Array  # []  R_freq = −0.1·(AC power share outside the band), in [−0.1, 0]
    reward_offset: jax.Array  # []  R_offset = −|m − θ_off|/π
    reward_amp: jax.Array  # []  R_amp = −h(a/A_des)
    peak_frequency: jax.Array  # []  Hz, f_k of the strongest AC bin
    mean: jax.Array  # []  m, rad, mean of s
    std: jax.Array  # []  a, rad, population standard deviation of s


def nlr_reward_terms(signal: jax.Array, dt: float, config: NLRPendulumConfig) -> NLRRewardTerms:
    """The NLR pendulum's reward terms of a signal s (docs/pendulum.md#reward).

    With X = FFT(s) over n samples, bins k = 0..n//2 at f_k = k/(n·dt), P_0 = |X_0|² and
    P_k = 2|X_k|² (k ≥ 1): m = X_0/n, a = √(Σ_{k≥1} P_k)/n, p_k = P_k/(Σ_{k≥1} P_k + 1e-6),
    R_freq = −0.1·Σ_{k≥1} p_k·[f_k ≤ f_des or f_k ≥ 1.2 f_des]. For odd n (the reference's
    201) a is exactly the population std; for even n the doubled Nyquist bin would overcount it,
    as the reference's formula would.

    Args:
      signal: [n] s_t = θ_t − π, rad.
      dt: s, the sample spacing.
      config: T_des, theta_offset, amplitude_std_target.
    Returns:
      An `NLRRewardTerms`.
    """
    n = signal.shape[-1]
    spectrum = jnp.fft.rfft(signal)  # [n//2 + 1]
    power_ac = 2.0 * jnp.abs(spectrum[1:]) ** 2  # P_k, k ≥ 1
    freqs = jnp.arange(1, spectrum.shape[0], dtype=signal.dtype) / (n * dt)
    total_ac = jnp.sum(power_ac)
    f_des = 1.0 / config.T_des
    outside_band = (freqs <= f_des) | (freqs >= 1.2 * f_des)
    share_outside = jnp.sum(jnp.where(outside_band, power_ac, 0.0)) / (total_ac + 1e-6)
    mean = jnp.real(spectrum[0]) / n
    std = jnp.sqrt(total_ac) / n
    ratio = std / config.amplitude_std_target
    # The 1e-8 slope below the target only breaks ties (reference: "for sake of unique optimality").
    amp_penalty = jnp.clip(ratio - 1.0, 0.0, 10.0) + 1e-8 * jnp.clip(1.0 - ratio, 0.0, 1.0)
    return NLRRewardTerms(
        reward_freq=-0.1 * share_outside,
        reward_offset=-jnp.abs(mean - config.theta_offset) / jnp.pi,
        reward_amp=-amp_penalty,
        peak_frequency=freqs[jnp.argmax(power_ac)],
        mean=mean,
        std=std,
    )


def terminal_reward_scale(discount: float, episode_length: int) -> float:
    """C_R = 20(1−γ^T)/((1−γ)γ^T) (reference r_coeff; 12927.637 for γ = 0.99, T = 200)."""
    tail = discount**episode_length
    return PER_STEP_SCALE * (1.0 - tail) / ((1.0 - discount) * tail)


def swing_torque(config: NLRPendulumConfig) -> float:
    """β for the NLR pendulum: the peak torque of the target swing, N·m.

    s = θ − π obeys s̈ = −(3g/2l) sin s + 3u/(ml²). Holding s at θ_off takes
    u₀ = (mgl/2) sin θ_off; a sinusoid of std A (peak √2·A) at ω = 2π/T_des about it takes
    u₁ = (ml²/3)·√2·A·|ω² − (3g/2l) cos θ_off| (linearised). β = u₀ + u₁: 16.2 N·m for v1
    (θ_off = π/6, A = 0.2, 2 Hz); open-loop from a matched initial velocity, u₀ + u₁ sin ωt
    indeed swings with std 0.21 about 0.535 rad in the Euler dynamics. The 80 N·m clip is far
    above what the task needs.
    """
    cfg = config
    omega = 2.0 * math.pi / cfg.T_des
    stiffness = 3.0 * cfg.g / (2.0 * cfg.l)
    hold = 0.5 * cfg.m * cfg.g * cfg.l * math.sin(cfg.theta_offset)
    peak = math.sqrt(2.0) * cfg.amplitude_std_target
    swing = cfg.m * cfg.l**2 / 3.0 * peak * abs(omega**2 - stiffness * math.cos(cfg.theta_offset))
    return abs(hold) + swing


def null_reward_gap(config: NLRPendulumConfig) -> float:
    """α for the NLR pendulum: the per-step-equivalent reward a null policy loses, 20·|R_null|.

    u ≡ 0 leaves the pendulum hanging with |s| ≤ 0.1 at its 0.62 Hz natural frequency: all AC
    power is out of band (R_freq = −0.1), the mean misses the offset by θ_off (R_offset =
    −θ_off/π) and the swing is below target (R_amp ≈ 0); a good policy scores R ≈ 0. The terminal
    C_R·R is worth 20·R per step after discounting, so α = 20·(0.1 + θ_off/π): 5.33 for v1.
    """
    return PER_STEP_SCALE * (0.1 + abs(config.theta_offset) / math.pi)


class NLRPendulum(PendulumFamily):
    """The NLR pendulum as a pure Brax env (observation (cos θ, sin θ, θ̇), one torque).

    Each step records θ_{t+1} − π in the state's signal buffer; the last step (t + 1 = T) pays
    C_R·(R_freq + R_offset + R_amp) from `nlr_reward_terms` of the full T+1 samples and puts the
    unscaled terms and statistics in `state.metrics` (0 on earlier steps, so an episode sum of a
    metric, e.g. Brax's episode_metrics, is its terminal value).

    TDPO defaults (appendix C.9), per variant: β = `swing_torque` (16.2 N·m for v1; the torque
    of the target swing, not the 80 N·m clip) and α = `null_reward_gap` (5.33 for v1). For v1 that
    gives C₂ = 100·5.33/16.2² = 2.04, δ_max = 16200, σ₀ = 1.62 N·m.

    CG damping λ = 0.01 (the pendulum family's `CG_DAMPING`), not the reference leg's 2: C.9
    gives no rule for λ, and on v1 λ decides whether TDPO ever swings. Sweeps of 400-500
    iterations (python -m tdpo_jax.sweep, CPU, seed 0 unless noted): λ ≥ 1 stalls at payoff
    ≈ −1.97 (offset held, no swing); λ = 0.01 reaches −0.05 to −0.08 on all of seeds 0-3;
    λ = 0.03 reaches −0.05; λ = 0.003 reaches only −0.19 (σ₀ 1.62) or −1.26 (σ₀ 0.5) with the C.9
    C₂. A 10× smaller C₂ learns faster on some seeds but stalls at −1.88 on seed 3, so the C.9 C₂
    stays.
    """

    def __init__(self, config: NLRPendulumConfig) -> None:
        self._config = config
        self._reward_scale = terminal_reward_scale(config.discount, config.episode_length)

    @classmethod
    def default_config(cls) -> NLRPendulumConfig:
        """The reference base class: T_des 0.5 s, offset π/2, std target 0.1 (never registered
        in the reference; our `pendulum_nlr`)."""
        return NLRPendulumConfig()

    @property
    def config(self) -> NLRPendulumConfig:
        return self._config

    @property
    def terminal_reward_scale(self) -> float:
        """C_R, the factor of the terminal reward."""
        return self._reward_scale

    def reset(self, rng: jax.Array) -> State:
        """θ ~ U[π − 0.1, π + 0.1], θ̇ ~ U[−0.02, 0.02] from `rng`; s_0 = θ_0 − π recorded."""
        cfg = self._config
        theta, theta_dot = uniform_initial_state(rng, math.pi, cfg.init_angle, cfg.init_speed)
        signal = jnp.zeros((cfg.episode_length + 1,), theta.dtype).at[0].set(theta - jnp.pi)
        physics = NLRPendulumState(theta, theta_dot, jnp.zeros((), jnp.int32), signal)
        zero = jnp.zeros((), theta.dtype)
        metrics = {name: zero for name in NLRRewardTerms._fields}
        return State(physics, observe(theta, theta_dot), zero, zero, metrics, {})

    def step(self, state: State, action: jax.Array) -> State:
        """One control step; `action` is [1] N·m, clipped to ±max_torque."""
        cfg = self._config
        physics: NLRPendulumState = state.pipeline_state
        dtype = physics.theta.dtype
        torque = clip_torque(jnp.reshape(jnp.asarray(action, dtype), ()), cfg)
        theta, theta_dot = euler_step(physics.theta, physics.theta_dot, torque, cfg)
        step = physics.step + 1
        # Past the end (only if a caller keeps stepping after done) the sample is dropped.
        signal = physics.signal.at[step].set(theta - jnp.pi, mode="drop")
        last = step == cfg.episode_length
        # Scored every step and masked: under vmap a lax.cond would evaluate both branches anyway.
        terms = nlr_reward_terms(signal, cfg.dt, cfg)
        total = terms.reward_freq + terms.reward_offset + terms.reward_amp
        reward = jnp.where(last, self._reward_scale * total, 0.0)
        metrics = {name: jnp.where(last, value, 0.0) for name, value in terms._asdict().items()}
        return state.replace(
            pipeline_state=NLRPendulumState(theta, theta_dot, step, signal),
            obs=observe(theta, theta_dot),
            reward=reward,
            done=(step >= cfg.episode_length).astype(dtype),
            metrics=metrics,
        )

    def tdpo_scales(self) -> tuple[float, float]:
        """(β, α) = (`swing_torque`, `null_reward_gap`); see the class docstring."""
        return swing_torque(self._config), null_reward_gap(self._config)

    def lane_model(self) -> LaneModel:
        """The transition in lane form, for `rollout="kernel"`: the signal's DFT bins are
        accumulated as the episode runs (X_k += s_t·e^{−2πikt/n}, the twiddles read from a table),
        since the kernel cannot keep the whole signal or run an FFT; the terminal reward is
        `nlr_reward_terms`' formula on those bins (equal to the FFT's to rounding)."""
        cfg = self._config
        n = cfg.episode_length + 1
        bins = n // 2 + 1
        angles = 2.0 * np.pi * np.outer(np.arange(n), np.arange(bins)) / n  # [n, bins]
        twiddles = (jnp.asarray(np.cos(angles)), jnp.asarray(np.sin(angles)))

        def to_lanes(state: State) -> NLRLanes:  # a reset state: s_0 is the only sample yet
            physics = state.pipeline_state
            first = physics.signal[0]  # X_k = s_0·e^0 for every k
            return NLRLanes(physics.theta, physics.theta_dot, physics.step,
                            tuple(first for _ in range(bins)),
                            tuple(jnp.zeros_like(first) for _ in range(bins)))  # fmt: skip

        def step(lanes: NLRLanes, action: tuple, t, tables) -> tuple:
            cos_table, sin_table = tables
            torque = clip_torque(action[0], cfg)
            theta, theta_dot = euler_step(lanes.theta, lanes.theta_dot, torque, cfg)
            step_count = lanes.step + 1
            sample = theta - jnp.pi
            row = jnp.minimum(step_count, n - 1)  # past the end the sample is dropped (step)
            kept = jnp.where(step_count < n, sample, 0.0)
            real = tuple(r + kept * cos_table[row, k] for k, r in enumerate(lanes.real))
            imag = tuple(i - kept * sin_table[row, k] for k, i in enumerate(lanes.imag))
            last = step_count == cfg.episode_length
            total = _reward_from_bins(real, imag, n, cfg)
            reward = jnp.where(last, self._reward_scale * total, 0.0)
            obs = (jnp.cos(theta), jnp.sin(theta), theta_dot)
            done = step_count >= cfg.episode_length
            return NLRLanes(theta, theta_dot, step_count, real, imag), obs, reward, done

        return LaneModel(to_lanes, step, twiddles)


class NLRLanes(NamedTuple):
    """The NLR pendulum's lane state: the physics and the signal's running DFT bins."""

    theta: jax.Array
    theta_dot: jax.Array
    step: jax.Array
    real: tuple  # Re X_k, k = 0..n//2
    imag: tuple  # Im X_k


def _reward_from_bins(real: tuple, imag: tuple, n: int, config: NLRPendulumConfig):
    """R_freq + R_offset + R_amp of `nlr_reward_terms` from the DFT bins X_k (per-bin scalars)."""
    f_des = 1.0 / config.T_des
    power = [2.0 * (r * r + i * i) for r, i in zip(real[1:], imag[1:], strict=True)]
    total_ac, outside = power[0], None
    for p in power[1:]:
        total_ac = total_ac + p
    for k, p in enumerate(power, start=1):
        frequency = k / (n * config.dt)
        if frequency <= f_des or frequency >= 1.2 * f_des:  # a static mask: freqs are constants
            outside = p if outside is None else outside + p
    share_outside = (0.0 * total_ac if outside is None else outside) / (total_ac + 1e-6)
    mean = real[0] / n
    ratio = (jnp.sqrt(total_ac) / n) / config.amplitude_std_target
    amp_penalty = jnp.clip(ratio - 1.0, 0.0, 10.0) + 1e-8 * jnp.clip(1.0 - ratio, 0.0, 1.0)
    return -0.1 * share_outside - jnp.abs(mean - config.theta_offset) / jnp.pi - amp_penalty
