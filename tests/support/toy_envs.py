"""Toy pure-JAX Brax envs for tests: small, deterministic, fast to compile.

* `SmoothOscillator`: smooth (no clipping, no wrap-around); the algorithm's tests.
* `Integrator`: easy to learn in a few thousand steps; the baselines' short trainings.
* `FallingPole`: smooth, but terminates early (as Brax's inverted_pendulum); branch sampling.
* `Unstable`: a simulation that diverges (its state overflows to inf within its episode).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State


class _ToyEnv(Env):
    """What every toy env shares: pure JAX, fixed sizes given as class attributes."""

    OBSERVATION_SIZE: int
    ACTION_SIZE: int

    @property
    def observation_size(self) -> int:
        return self.OBSERVATION_SIZE

    @property
    def action_size(self) -> int:
        return self.ACTION_SIZE

    @property
    def backend(self) -> str:
        return "jax"


class SmoothOscillator(_ToyEnv):
    """Two coupled damped pendulums q ∈ R², torques u ∈ R², explicit Euler; reward −(‖q‖² +
    0.1‖v‖² + 0.01‖u‖²). With `fixed_init` the initial state ignores the key, which Theorem 3.1
    needs."""

    OBSERVATION_SIZE, ACTION_SIZE = 4, 2

    def __init__(self, horizon: int = 20, dt: float = 0.05, fixed_init: bool = True):
        self.horizon, self.dt, self.fixed_init = horizon, dt, fixed_init

    @property
    def tdpo_defaults(self) -> dict:
        return {"horizon": self.horizon, "discount": 0.95}

    def reset(self, rng: jax.Array) -> State:
        if self.fixed_init:
            q = jnp.array([0.6, -0.4])
            v = jnp.array([0.1, 0.2])
        else:
            q = jax.random.uniform(rng, (2,), minval=-1.0, maxval=1.0)
            v = jnp.zeros(2)
        zero = jnp.zeros(())
        return State(
            pipeline_state=(q, v, jnp.zeros((), jnp.int32)),
            obs=jnp.concatenate([q, v]),
            reward=zero,
            done=zero,
            metrics={},
            info={},
        )

    def step(self, state: State, action: jax.Array) -> State:
        q, v, t = state.pipeline_state
        reward = -(jnp.sum(q**2) + 0.1 * jnp.sum(v**2) + 0.01 * jnp.sum(action**2))
        coupling = 0.3 * jnp.array([q[1] - q[0], q[0] - q[1]])
        v = v + self.dt * (-jnp.sin(q) - 0.1 * v + coupling + action)
        q = q + self.dt * v
        done = (t + 1 >= self.horizon).astype(q.dtype)
        return state.replace(
            pipeline_state=(q, v, t + 1), obs=jnp.concatenate([q, v]), reward=reward, done=done
        )


class Integrator(_ToyEnv):
    """Easy env for short trainings: x' = x + 0.2u, reward −(x − 0.5)², x₀ ~ U[−1, 1], T = 20.

    Holding u = 0 scores ≈ −0.58; steering to 0.5 within a few steps scores ≈ −0.1.
    """

    OBSERVATION_SIZE, ACTION_SIZE = 1, 1

    horizon = 20

    def reset(self, rng: jax.Array) -> State:
        x = jax.random.uniform(rng, (1,), minval=-1.0, maxval=1.0)
        zero = jnp.zeros(())
        return State((x, jnp.zeros((), jnp.int32)), x, zero, zero, {}, {})

    def step(self, state: State, action: jax.Array) -> State:
        x, t = state.pipeline_state
        reward = -jnp.sum((x - 0.5) ** 2)
        x = x + 0.2 * jnp.clip(action, -1.0, 1.0)
        done = (t + 1 >= self.horizon).astype(x.dtype)
        return state.replace(pipeline_state=(x, t + 1), obs=x, reward=reward, done=done)


class FallingPole(_ToyEnv):
    """An unstable pole, x'' = x + u (explicit Euler, dt 0.1), reward 1 − x² per step, `done` once
    |x| > 1: early termination, as Brax's inverted_pendulum, with a smooth reward. x₀ ~ U[−0.5, 0.5]
    and v₀ = 0, so an unsteered episode ends after 13 to 40 steps or more."""

    OBSERVATION_SIZE, ACTION_SIZE = 2, 1

    def __init__(self, horizon: int = 40):
        self.horizon = horizon

    @property
    def tdpo_defaults(self) -> dict:
        return {"horizon": self.horizon, "discount": 0.95}

    def reset(self, rng: jax.Array) -> State:
        x = jax.random.uniform(rng, (), minval=-0.5, maxval=0.5)
        zero = jnp.zeros_like(x)
        return State((x, zero), jnp.stack([x, zero]), zero, zero, {}, {})

    def step(self, state: State, action: jax.Array) -> State:
        x, v = state.pipeline_state
        v = v + 0.1 * (x + action[0])
        x = x + 0.1 * v
        done = (jnp.abs(x) > 1.0).astype(x.dtype)
        return state.replace(
            pipeline_state=(x, v), obs=jnp.stack([x, v]), reward=1 - x**2, done=done
        )


class Unstable(Integrator):
    """A simulation that diverges: x' = 10x + u, reward −x², x₀ ~ U[0.5, 1], T = 60. In float32
    x overflows to inf near step 40, so every payoff of it is −inf or NaN, whatever the policy."""

    horizon = 60

    @property
    def tdpo_defaults(self) -> dict:
        return {"horizon": self.horizon, "discount": 0.95}

    def reset(self, rng: jax.Array) -> State:
        x = jax.random.uniform(rng, (1,), minval=0.5, maxval=1.0)
        zero = jnp.zeros(())
        return State((x, jnp.zeros((), jnp.int32)), x, zero, zero, {}, {})

    def step(self, state: State, action: jax.Array) -> State:
        x, t = state.pipeline_state
        x = 10.0 * x + action
        done = (t + 1 >= self.horizon).astype(x.dtype)
        return state.replace(pipeline_state=(x, t + 1), obs=x, reward=-jnp.sum(x**2), done=done)
