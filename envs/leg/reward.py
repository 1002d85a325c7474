"""The leg's per-inner-step rewards r(s_j): the dense TDPO reward and the simplified one
(docs/leg.md#dense-reward).

Reference: SimIF.cpp:404-545 (SimplifiedRewardGiver), 626-866 (OriginalRewardGiver). Each reward
returns a vector (total, term_1, …, term_n) whose terms sum to the total, so the delay line and the
100 Hz mean carry the breakdown along with the reward (`reward_terms` names the entries).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from tdpo_jax.envs.leg.config import LegConfig

DENSE_TERMS = ("torque_smoothness", "foot_x", "posture", "torque", "velocity", "penalty")
SIMPLIFIED_TERMS = (
    "posture",
    "velocity",
    "foot_x",
    "ground_force",
    "foot_height",
    "knee_height",
    "penalty",
)


class RewardInputs(NamedTuple):
    """What r(s_j) reads: the observation and kinematics of s_j, and the last applied torques."""

    obs: jax.Array  # [4] o(s_j) = (θ_hip, θ_knee, ω̃_hip, ω̃_knee), ω̃ the NOISY velocity
    hip_z: jax.Array  # [] hip-center site height
    knee_z: jax.Array  # [] knee-center site height
    foot_x: jax.Array  # [] foot-center site x
    foot_z: jax.Array  # [] foot-center site height
    torque: jax.Array  # [2] τ = u_{j−1}, applied (post-saturation) torque of the previous step
    torque_old: jax.Array  # [2] τ_old = u_{j−2}
    foot_force_z: jax.Array  # [] world-z ground force on the foot (simplified reward only)
    touched: jax.Array  # [] bool, the foot has touched the ground at or before s_j


def reward_terms(config: LegConfig) -> tuple[str, ...]:
    """Names of the entries after the total in the vector the configured reward returns."""
    return DENSE_TERMS if config.reward == "dense" else SIMPLIFIED_TERMS


def constraint_violated(inputs: RewardInputs, config: LegConfig) -> jax.Array:
    """The dense reward's constraints (SimIF.cpp:704-716), checked on the NOISY ω̃."""
    theta_hip, theta_knee, omega_hip, omega_knee = inputs.obs
    lo_h, hi_h = config.theta_hip_bounds
    lo_k, hi_k = config.theta_knee_bounds
    return (
        (jnp.abs(omega_hip) > config.omega_maxabs)
        | (jnp.abs(omega_knee) > config.omega_maxabs)
        | (theta_hip < lo_h)
        | (theta_hip > hi_h)
        | (theta_knee < lo_k)
        | (theta_knee > hi_k)
        | (inputs.hip_z < config.hip_minimum_z)
        | (inputs.knee_z < config.knee_minimum_z)
    )


def _squared_norm(values) -> jax.Array:
    first, second = values
    return first * first + second * second


def dense_reward(inputs: RewardInputs, config: LegConfig) -> tuple:
    """The TDPO reward: −100 on a constraint violation and NOTHING else; otherwise
    r = −c_s‖τ − τ_old‖² − 1000·foot_x² − 100·((hip_z − foot_z) − h)² − 1e-4‖τ‖² − 0.1‖ω̃‖²
    with c_s = torque_smoothness_coeff (2000) and h = posture_height (0.1).

    Written on scalars (a [2] or [4] field may be an array or a tuple), so it serves one lane
    and a block of [B] lanes in the rollout kernel alike.

    Returns:
      7 entries (total, torque_smoothness, foot_x, posture, torque, velocity, penalty).
    """
    _, _, omega_hip, omega_knee = inputs.obs
    torque_change = [t - old for t, old in zip(inputs.torque, inputs.torque_old, strict=True)]
    terms = (
        -config.torque_smoothness_coeff * _squared_norm(torque_change),
        -1000.0 * inputs.foot_x**2,
        -100.0 * ((inputs.hip_z - inputs.foot_z) - config.posture_height) ** 2,
        -1e-4 * _squared_norm(inputs.torque),
        -0.1 * _squared_norm((omega_hip, omega_knee)),
    )
    violated = constraint_violated(inputs, config)
    terms = tuple(jnp.where(violated, 0.0, term) for term in terms)
    penalty = jnp.where(violated, -config.constraint_penalty, jnp.zeros_like(terms[0]))
    return _with_total((*terms, penalty))


def simplified_reward(inputs: RewardInputs, config: LegConfig) -> tuple:
    """The paper's R_posture … R_knee-height reward (C++ form: posture errors are not wrapped).

    R_posture = −|θ_h + π/4| − |θ_k + π/2|; R_velocity = −0.08(|ω̃_h| + |ω̃_k|);
    R_foot_x = −10|foot_x|·1[knee_z < 0.2]; once the foot has touched the ground:
    R_ground_force = 0.5·min(0, F_z − 7.6), R_foot_height = −10|foot_z|,
    R_knee_height = −15|knee_z − 0.1|. No constraint penalties (`penalty` is 0 unless unstable).

    Returns:
      8 entries (total, posture, velocity, foot_x, ground_force, foot_height, knee_height,
      penalty), on scalars like `dense_reward`.
    """
    theta_hip, theta_knee, omega_hip, omega_knee = inputs.obs
    touched = inputs.touched
    terms = (
        -jnp.abs(theta_hip + math.pi / 4) - jnp.abs(theta_knee + math.pi / 2),
        -0.08 * (jnp.abs(omega_hip) + jnp.abs(omega_knee)),
        jnp.where(inputs.knee_z < 0.2, -10.0 * jnp.abs(inputs.foot_x), 0.0),
        jnp.where(touched, 0.5 * jnp.minimum(inputs.foot_force_z - 7.6, 0.0), 0.0),
        jnp.where(touched, -10.0 * jnp.abs(inputs.foot_z), 0.0),
        jnp.where(touched, -15.0 * jnp.abs(inputs.knee_z - 0.1), 0.0),
        jnp.zeros_like(theta_hip),
    )
    return _with_total(terms)


def reward_entries(inputs: RewardInputs, config: LegConfig) -> tuple:
    """The configured reward's (total, terms…), one scalar (or [B] lane vector) each."""
    if config.reward == "dense":
        return dense_reward(inputs, config)
    return simplified_reward(inputs, config)


def reward_vector(inputs: RewardInputs, config: LegConfig) -> jax.Array:
    """The configured reward's (total, terms…) vector."""
    return jnp.stack(reward_entries(inputs, config))


def unstable_reward(config: LegConfig, dtype: jnp.dtype) -> jax.Array:
    """(total, terms…) after the simulation went NaN: −constraint_penalty (SimIF.cpp:861-866)."""
    vector = jnp.zeros((1 + len(reward_terms(config)),), dtype)
    return vector.at[0].set(-config.constraint_penalty).at[-1].set(-config.constraint_penalty)


def unstable_entries(config: LegConfig, like: jax.Array) -> tuple:
    """`unstable_reward` as entries shaped like `like` (one lane, or [B] lanes)."""
    zero, penalty = jnp.zeros_like(like), jnp.full_like(like, -config.constraint_penalty)
    return (penalty, *(zero for _ in reward_terms(config)[:-1]), penalty)


def _with_total(terms: tuple) -> tuple:
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return (total, *terms)
