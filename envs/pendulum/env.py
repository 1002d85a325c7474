"""Gym's stand-up pendulum (`Pendulum-v0`, gym 0.15.3) with the paper's long-horizon, delayed and
non-local-reward variants (docs/pendulum.md#stand-up-pendulum; experiments E4, E5, E6).

One step from (θ, θ̇) with command u: the applied torque is the command issued `action_delay` steps
earlier, clipped to ±max_torque; the cost wrap(θ)² + 0.1 θ̇² + 0.001 u² is taken on the pre-step
state; then the semi-implicit Euler step of `dynamics`. The reward is −cost, **not**
multiplied by dt, so the 5x / 25x variants' returns are about 5x / 25x larger. With
`reward_every = k` those rewards are held back and paid every k steps (E6).

TDPO defaults (`tdpo_defaults`; measurements and sweeps in `defaults`' docstring): the
stand-up pendulums train with the discount of a 1 s horizon, γ = 1 − dt/1 s (0.5 s once the delay
reaches 0.15 s), and are scored with Table 3's γ (`payoff_discount`); with C.9's C₂ = 125 and
γ = 0.99 TDPO stalls near −3.6 because over ~100 steps the swing-up's return jumps with small
torque changes and the DeVine gradient is noise (SNR 0.014). With γ 0.95, C₂ 12.5 and 8
line-search states `pendulum` reaches −1.246 ± 0.005 (8 seeds, 1.5·10⁷ env steps; Brax PPO
−1.269 ± 0.005). Reference behaviour: `--discount 0.99 --wasserstein-coef 125
--line-search-states 24`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

from tdpo_jax.envs.base import LaneModel
from tdpo_jax.envs.pendulum.defaults import (
    STAND_UP_REWARD_GAP,
    pendulum_tdpo_defaults,
    stand_up_overrides,
)
from tdpo_jax.envs.pendulum.dynamics import (
    angle_normalize,
    clip_torque,
    euler_step,
    observe,
    uniform_initial_state,
)
from tdpo_jax.envs.validation import AT_LEAST_ONE, DISCOUNT, NON_NEGATIVE, POSITIVE

# The ranges of the fields both pendulum configs have (`tdpo_jax.envs.validation`).
COMMON_RANGES = {
    "dt": POSITIVE,
    "episode_length": AT_LEAST_ONE,
    "max_torque": POSITIVE,
    "max_speed": POSITIVE,
    "m": POSITIVE,
    "l": POSITIVE,
    "init_angle": NON_NEGATIVE,
    "init_speed": NON_NEGATIVE,
    "discount": DISCOUNT,
}


@dataclasses.dataclass(frozen=True)
class PendulumConfig:
    """Settings of the stand-up pendulum (gym names in brackets). Changing them recompiles."""

    dt: float = 0.05
    """Control and integration step, s [dt]."""
    episode_length: int = 200
    """Steps per episode; done = 1 on the last one [TimeLimit max_episode_steps]."""
    max_torque: float = 2.0
    """Torque clip, N·m [max_torque]."""
    max_speed: float = 8.0
    """Angular-velocity clip, rad/s [max_speed]."""
    g: float = 10.0
    """Gravity, m/s² [g]."""
    m: float = 1.0
    """Rod mass, kg [m]."""
    l: float = 1.0
    """Rod length, m [l]."""
    init_angle: float = math.pi
    """Reset draws θ ~ U[−init_angle, init_angle], rad [high[0]]."""
    init_speed: float = 1.0
    """Reset draws θ̇ ~ U[−init_speed, init_speed], rad/s [high[1]]."""
    reward_every: int = 1
    """k (E6): rewards are held back and paid every k steps and at the last step; 1 = gym."""
    payment_discount: float = 0.99
    """ρ compounding held-back rewards (C++ sparse_rew_outer_discrate, whose value is not in the
    reference tree; 0.99 = the γ that payoffs are compared at is inferred). See `Pendulum`."""
    action_delay: int = 0
    """d (E5): the torque applied at step t is the one commanded at step t − d."""
    discount: float = 0.99
    """γ of the env's payoff metric (Table 3: 0.99 / 0.998 / 0.9996; tdpo_defaults'
    payoff_discount, what `tdpo_jax.evaluate` scores with). TDPO trains with a shorter horizon
    (`defaults.stand_up_overrides`)."""

    RANGES: ClassVar[dict[str, tuple[Any, str]]] = {
        **COMMON_RANGES,
        "reward_every": AT_LEAST_ONE,
        "payment_discount": (lambda v: 0 < v <= 1, "0 < payment_discount ≤ 1"),
        "action_delay": (lambda v: v >= 0, "an integer ≥ 0"),
    }

    def __post_init__(self) -> None:
        if self.reward_every < 1 or self.action_delay < 0 or self.episode_length < 1:
            raise ValueError(
                "need reward_every >= 1, action_delay >= 0 and episode_length >= 1, got "
                f"{self.reward_every}, {self.action_delay}, {self.episode_length}"
            )


class PendulumState(NamedTuple):
    """Physics and bookkeeping of one episode (Brax `State.pipeline_state`)."""

    theta: jax.Array  # []  rad, not wrapped; 0 is upright
    theta_dot: jax.Array  # []  rad/s
    step: jax.Array  # []  int32, steps taken since reset
    command_queue: jax.Array  # [action_delay]  N·m, commands not yet applied, oldest first
    held_reward: jax.Array  # []  ρ-compounded rewards since the last payment (reward_every > 1)


class PendulumFamily(Env):
    """What every pendulum env shares: observation (cos θ, sin θ, θ̇), one torque, pure JAX, and
    TDPO defaults from the subclass's `tdpo_scales()` (β, α) and its config's T, γ and dt."""

    _config: Any  # the subclass's frozen config (episode_length, discount, dt, ...)

    def tdpo_scales(self) -> tuple[float, float]:
        """(β, α): the action and per-step reward scales of appendix C.9."""
        raise NotImplementedError

    @property
    def observation_size(self) -> int:
        return 3

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "jax"

    @property
    def tdpo_defaults(self) -> dict[str, Any]:
        """TDPO settings for this variant; the β/α derivation is in the class docstring."""
        cfg = self._config
        action_scale, reward_scale = self.tdpo_scales()
        return pendulum_tdpo_defaults(
            horizon=cfg.episode_length,
            discount=cfg.discount,
            dt=cfg.dt,
            action_scale=action_scale,
            reward_scale=reward_scale,
        )


class Pendulum(PendulumFamily):
    """Gym's stand-up pendulum as a pure Brax env (observation (cos θ, sin θ, θ̇), one torque).

    Delay (E5, `action_delay = d`): the state keeps a FIFO of the last d commands, pre-filled
    with zeros at reset, so the first d applied torques are 0 (the motor has been told nothing
    yet). (code_cgym's C++ delay buffer instead fills with the first command; zeros keep `reset`
    independent of the policy.) The cost's 0.001u² uses the applied torque, as in the C++.

    Non-local reward (E6, `reward_every = k`): each step's reward r_t is held back; at every k-th
    step and at the last step the env pays Σ_{i<n} ρ^{i−n} r_{t0+i} over the n held rewards and
    pays 0 otherwise (code_cgym src/pendulum/SimIF.cpp, sparse_rew_accumlator / discount). With
    ρ = γ the discounted payoff Σ_t γ^t paid_t is exactly (1/γ)·Σ_t γ^t r_t for every
    trajectory, so all k give comparable payoffs (the 1/γ is the same one-step convention as the
    NLR pendulum's C_R); with ρ = 1 the paid rewards are plain sums and the undiscounted return
    is unchanged.

    TDPO defaults: appendix C.9 with β = max_torque = 2 N·m, since a good swing-up policy
    saturates the motor, and α = STAND_UP_REWARD_GAP = 5 per step (null −6.1 vs good −1.5), i.e.
    C₂ = 100·5/2² = 125, δ_max = 2000, σ₀ = 0.2 N·m for every variant (the per-step rewards, and
    thus α, do not change with dt, delay or, with ρ = γ, payment interval); then the stand-up
    overrides of `defaults`, chosen by sweeps: training γ = 1 − dt/τ (τ = 1 s; 0.5 s
    for delays ≥ 0.15 s), C₂ = 12.5, 8 line-search states, scored at `config.discount`.
    """

    def __init__(self, config: PendulumConfig) -> None:
        self._config = config

    @classmethod
    def default_config(cls) -> PendulumConfig:
        """gym 0.15.3 Pendulum-v0: dt 0.05 s, 200 steps, ±2 N·m, no delay, reward every step."""
        return PendulumConfig()

    @property
    def config(self) -> PendulumConfig:
        return self._config

    def reset(self, rng: jax.Array) -> State:
        """θ ~ U[−π, π], θ̇ ~ U[−1, 1] from `rng` (gym: np_random.uniform(−high, high))."""
        cfg = self._config
        theta, theta_dot = uniform_initial_state(rng, 0.0, cfg.init_angle, cfg.init_speed)
        zero = jnp.zeros((), theta.dtype)
        physics = PendulumState(
            theta=theta,
            theta_dot=theta_dot,
            step=jnp.zeros((), jnp.int32),
            command_queue=jnp.zeros((cfg.action_delay,), theta.dtype),
            held_reward=zero,
        )
        metrics = {"stand_up_reward": zero, "applied_torque": zero}
        return State(physics, observe(theta, theta_dot), zero, zero, metrics, {})

    def step(self, state: State, action: jax.Array) -> State:
        """One control step; `action` is [1] N·m (the command, before delay and clipping)."""
        physics: PendulumState = state.pipeline_state
        dtype = physics.theta.dtype
        command = jnp.reshape(jnp.asarray(action, dtype), ())
        lanes = physics._replace(command_queue=tuple(physics.command_queue))
        lanes, reward, done, (cost, torque) = self._advance(lanes, command)
        queue = jnp.stack(lanes.command_queue) if lanes.command_queue else physics.command_queue
        metrics = {"stand_up_reward": -cost, "applied_torque": torque}
        return state.replace(
            pipeline_state=lanes._replace(command_queue=queue),
            obs=observe(lanes.theta, lanes.theta_dot),
            reward=reward,
            done=done.astype(dtype),
            metrics=metrics,
        )

    def _advance(self, s: PendulumState, command: jax.Array) -> tuple:
        """The transition on scalars, or on [B] lanes (the command queue a tuple of d values):
        (state, reward, done, (cost, applied torque))."""
        cfg = self._config
        commanded, queue = (command, ()) if not s.command_queue else (
            s.command_queue[0], (*s.command_queue[1:], command))  # fmt: skip
        torque = clip_torque(commanded, cfg)
        cost = angle_normalize(s.theta) ** 2 + 0.1 * s.theta_dot**2 + 0.001 * torque**2
        theta, theta_dot = euler_step(s.theta, s.theta_dot, torque, cfg)
        step = s.step + 1
        last = step >= cfg.episode_length
        reward, held = self._pay(s.held_reward, -cost, step, last)
        return PendulumState(theta, theta_dot, step, queue, held), reward, last, (cost, torque)

    def lane_model(self) -> LaneModel:
        """The transition in lane form, for `rollout="kernel"` (`tdpo_jax.rollout_kernel`)."""

        def to_lanes(state: State) -> PendulumState:
            physics = state.pipeline_state
            return physics._replace(command_queue=tuple(physics.command_queue))

        def step(lanes: PendulumState, action: tuple, t, tables) -> tuple:
            lanes, reward, done, _ = self._advance(lanes, action[0])
            obs = (jnp.cos(lanes.theta), jnp.sin(lanes.theta), lanes.theta_dot)
            return lanes, obs, reward, done

        return LaneModel(to_lanes, step)

    def _pay(
        self, held: jax.Array, reward: jax.Array, step: jax.Array, last: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        """(paid reward, new held reward) for the `step`-th reward (see the class docstring)."""
        k = self._config.reward_every
        if k == 1:
            return reward, held
        # held_n = Σ_{i<n} ρ^{i−n} r_i satisfies held_n = (held_{n−1} + r_{n−1}) / ρ.
        held = (held + reward) / self._config.payment_discount
        pay = (step % k == 0) | last
        return jnp.where(pay, held, 0.0), jnp.where(pay, 0.0, held)

    @property
    def tdpo_defaults(self) -> dict[str, Any]:
        """The family's C.9 defaults with the stand-up overrides (`defaults`):
        `discount` = 1 − dt/τ (τ = 1 s, 0.5 s for delays ≥ 0.15 s), `payoff_discount` = Table
        3's γ, `wasserstein_coef` = 12.5, `line_search_states` = 8."""
        cfg = self._config
        overrides = stand_up_overrides(cfg.dt, cfg.action_delay, cfg.reward_every, cfg.discount)
        return {**super().tdpo_defaults, **overrides}

    def tdpo_scales(self) -> tuple[float, float]:
        """(β, α) = (torque limit, STAND_UP_REWARD_GAP); see the class docstring."""
        return self._config.max_torque, STAND_UP_REWARD_GAP
