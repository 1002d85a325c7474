"""Deterministic policy rollouts of any Brax env as one `lax.scan` (memory O(1) in the horizon).

One function serves the greedy base trajectory, the perturbed DeVine branch and the line search:
the action is μ_θ(o_t) + offset for branch_time ≤ t < branch_time + window and μ_θ(o_t) otherwise,
and the scan carries only the env state, running discounted sums and the window's record.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

from tdpo_jax.policy import Params, apply_policy


class RolloutResult(NamedTuple):
    """Per-rollout outputs (add a leading batch axis under vmap)."""

    discounted_return: jax.Array  # []  η = Σ_{t<T} γ_p^t r_t, γ_p = payoff_discount (default γ)
    undiscounted_return: jax.Array  # []  Σ_{t<T} r_t
    branch_return: jax.Array  # [] or [K]  Q = Σ_{t≥t_b} γ^{t−t_b} r_t, from the branch time
    steps: jax.Array  # []  steps before `done` (reference: done_steps)
    window_obs: jax.Array  # [L, obs] or [K, L, obs]  o_t for t in the window
    window_actions: jax.Array  # [L, act] or [K, L, act]  applied output (+ offset) in the window


class _Carry(NamedTuple):
    state: State
    alive: jax.Array  # [] 1 until the env reports done; later rewards count 0 (reference padding)
    discounted_return: jax.Array
    undiscounted_return: jax.Array
    branch_return: jax.Array
    steps: jax.Array
    window_obs: jax.Array
    window_actions: jax.Array


def rollout(
    env: Env,
    params: Params,
    reset_key: jax.Array,
    *,
    horizon: int,
    discount: jax.Array | float,
    branch_time: jax.Array | int = 0,
    offset: jax.Array | None = None,
    window: int = 0,
    payoff_discount: jax.Array | float | None = None,
    unroll: int = 1,
) -> RolloutResult:
    """Rolls out μ_θ for `horizon` steps from `env.reset(reset_key)`.

    Args:
      env: any Brax env (not auto-reset-wrapped: after `done` rewards are padded with 0).
      params: policy parameters.
      reset_key: key of the initial state; the same key replays the same episode.
      horizon: T, static.
      discount: γ.
      branch_time: t_b, start of the perturbation window and of the Q sum; or [K] branch times
        (a base run shared by K DeVine branches): then `branch_return` is [K] and the window
        records are [K, L, ·], and the offset applies in the window of the first.
      offset: [act] added to the action for t_b ≤ t < t_b + window; None means greedy.
      window: L, static length of the perturbation window and of the recorded window.
      payoff_discount: γ_p of `discounted_return` when the env's payoff metric uses another γ
        than training (None: `discount`); `branch_return` always uses `discount`.
      unroll: time steps written out per trip of the scan (static; the same result): on a GPU
        every loop trip costs launches and copies of the carry of its own, so fewer trips can
        be faster at the price of a longer compile (TDPOConfig.scan_unroll).
    Returns:
      A `RolloutResult`.
    """
    state = env.reset(reset_key)
    dtype = state.obs.dtype
    action_size = env.action_size
    offset = jnp.zeros((action_size,), dtype) if offset is None else offset
    discount = jnp.asarray(discount, dtype)
    payoff_discount = discount if payoff_discount is None else jnp.asarray(payoff_discount, dtype)
    branch_time = jnp.asarray(branch_time, jnp.int32)
    times = jnp.atleast_1d(branch_time)  # [K]
    num_branches = times.shape[0]
    zero = jnp.zeros((), dtype)
    carry = _Carry(
        state=state,
        alive=jnp.ones((), dtype),
        discounted_return=zero,
        undiscounted_return=zero,
        branch_return=jnp.zeros((num_branches,), dtype),
        steps=jnp.zeros((), jnp.int32),
        window_obs=jnp.zeros((num_branches, window, state.obs.shape[-1]), dtype),
        window_actions=jnp.zeros((num_branches, window, action_size), dtype),
    )
    branches = jnp.arange(num_branches)

    def step(carry: _Carry, t: jax.Array) -> tuple[_Carry, None]:
        since_branch = t - times  # [K]
        in_window = (since_branch >= 0) & (since_branch < window)
        action = apply_policy(params, carry.state.obs) + jnp.where(in_window[0], offset, 0.0)
        next_state = env.step(carry.state, action)
        reward = carry.alive * next_state.reward
        # γ^t by a power, not a running product: over 8000 float32 steps a product drifts ~5e-4.
        branch_weight = jnp.where(since_branch >= 0, discount ** since_branch.astype(dtype), 0.0)
        slot = jnp.clip(since_branch, 0, max(window - 1, 0))
        record = jnp.where(in_window, 1.0, 0.0).astype(dtype)[:, None]
        window_obs, window_actions = carry.window_obs, carry.window_actions
        if window:
            window_obs = window_obs.at[branches, slot].set(
                record * carry.state.obs + (1 - record) * window_obs[branches, slot]
            )
            window_actions = window_actions.at[branches, slot].set(
                record * action + (1 - record) * window_actions[branches, slot]
            )
        new = _Carry(
            state=next_state,
            alive=carry.alive * (1.0 - next_state.done.astype(dtype)),
            discounted_return=carry.discounted_return + payoff_discount ** t.astype(dtype) * reward,
            undiscounted_return=carry.undiscounted_return + reward,
            branch_return=carry.branch_return + branch_weight * reward,
            steps=carry.steps + (carry.alive > 0).astype(jnp.int32),
            window_obs=window_obs,
            window_actions=window_actions,
        )
        return new, None

    carry, _ = jax.lax.scan(step, carry, jnp.arange(horizon, dtype=jnp.int32), unroll=unroll)
    per_branch = (carry.branch_return, carry.window_obs, carry.window_actions)
    if branch_time.ndim == 0:  # one branch: no K axis
        per_branch = tuple(x[0] for x in per_branch)
    return RolloutResult(
        discounted_return=carry.discounted_return,
        undiscounted_return=carry.undiscounted_return,
        branch_return=per_branch[0],
        steps=carry.steps,
        window_obs=per_branch[1],
        window_actions=per_branch[2],
    )


def record_trajectory(
    env: Env,
    params: Params,
    reset_key: jax.Array,
    horizon: int,
    keep: Callable[[State], Any] | None = None,
) -> tuple[Any, jax.Array]:
    """Greedy rollout that keeps every state and action (O(T) memory: for evaluation plots).

    `keep(state)` picks what is kept of each state (default: all of it); a few fields keep an
    8000-step leg episode small.

    Returns:
      (kept states stacked over [T], actions [T, act]); states[t] is the state after action t.
    """
    keep = keep or (lambda state: state)

    def step(state: State, _: None) -> tuple[State, tuple[Any, jax.Array]]:
        action = apply_policy(params, state.obs)
        next_state = env.step(state, action)
        return next_state, (keep(next_state), action)

    _, (states, actions) = jax.lax.scan(step, env.reset(reset_key), None, length=horizon)
    return states, actions
