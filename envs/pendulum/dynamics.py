"""The gym pendulum's physics, shared by the stand-up pendulum and the NLR pendulum
(docs/pendulum.md).

Both environments integrate gym 0.15.3 `Pendulum-v0` with its semi-implicit Euler step; only the
torque limit, the reset ranges and the reward differ. θ = 0 is upright and θ is never wrapped in the
state (the stand-up cost wraps it; the NLR reward needs it unwrapped).
"""

from __future__ import annotations

from typing import Protocol

import jax
import jax.numpy as jnp


class PendulumPhysics(Protocol):
    """The config fields the dynamics read (both env configs have them)."""

    dt: float  # s, integration and control step
    g: float  # m/s², gravity
    m: float  # kg, rod mass
    l: float  # m, rod length
    max_speed: float  # rad/s, |θ̇| clip
    max_torque: float  # N·m, |u| clip


def clip_torque(command: jax.Array, physics: PendulumPhysics) -> jax.Array:
    """The torque the motor applies: the command clipped to ±max_torque (gym: np.clip(u, ...))."""
    return jnp.clip(command, -physics.max_torque, physics.max_torque)


def euler_step(
    theta: jax.Array, theta_dot: jax.Array, torque: jax.Array, physics: PendulumPhysics
) -> tuple[jax.Array, jax.Array]:
    """One gym pendulum step: update θ̇, then θ with the new θ̇, then clip θ̇.

    Args:
      theta: [] rad, pre-step angle (0 is upright).
      theta_dot: [] rad/s, pre-step angular velocity.
      torque: [] N·m, the applied (already clipped) torque.
      physics: dt, g, m, l, max_speed.
    Returns:
      (θ', θ̇'). θ' uses the unclipped θ̇', exactly as gym does (the clip comes after).
    """
    gravity = -3.0 * physics.g / (2.0 * physics.l) * jnp.sin(theta + jnp.pi)
    drive = 3.0 / (physics.m * physics.l**2) * torque
    new_theta_dot = theta_dot + (gravity + drive) * physics.dt
    new_theta = theta + new_theta_dot * physics.dt
    return new_theta, jnp.clip(new_theta_dot, -physics.max_speed, physics.max_speed)


def angle_normalize(theta: jax.Array) -> jax.Array:
    """θ wrapped to [−π, π) (gym: ((x + π) % 2π) − π; jnp.mod has numpy's sign convention)."""
    return jnp.mod(theta + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def observe(theta: jax.Array, theta_dot: jax.Array) -> jax.Array:
    """The observation [3]: (cos θ, sin θ, θ̇) (gym: _get_obs)."""
    return jnp.stack([jnp.cos(theta), jnp.sin(theta), theta_dot])


def uniform_initial_state(
    key: jax.Array, theta_center: float, theta_halfwidth: float, speed_halfwidth: float
) -> tuple[jax.Array, jax.Array]:
    """θ ~ U[c − w_θ, c + w_θ], θ̇ ~ U[−w_ω, w_ω], drawn together as gym's uniform(low, high).

    Returns:
      (θ, θ̇), each [] in JAX's default float dtype.
    """
    low = jnp.asarray([theta_center - theta_halfwidth, -speed_halfwidth], float)
    high = jnp.asarray([theta_center + theta_halfwidth, speed_halfwidth], float)
    draw = jax.random.uniform(key, (2,), dtype=low.dtype, minval=low, maxval=high)
    return draw[0], draw[1]
