"""Adaptive exploration scale: one Adam step of REINFORCE on log σ per iteration
(docs/algorithm.md#adaptive-exploration).

The loss is −(1/N) Σ_i Â_i·exp(log N(ε_i; 0, diag σ²) − stopgrad(·)), whose gradient w.r.t. log σ_j
is −(1/N) Σ_i Â_i (ε_ij²/σ_j² − 1), with raw (un-normalised, no baseline) advantages, as in the
reference's Explorer.update (xpo.py:999-1036). The mean stays 0 (reference init_mu=None).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

# torch.optim.Adam defaults, which the reference uses.
_ADAM = optax.scale_by_adam(b1=0.9, b2=0.999, eps=1e-8)


class ExplorerState(NamedTuple):
    log_std: jax.Array  # [act]  log σ of the DeVine perturbation
    adam: optax.OptState


def init_explorer(action_size: int, init_std: jax.Array | float, dtype: jnp.dtype) -> ExplorerState:
    """log σ = log σ₀ on every action dim, fresh Adam moments."""
    log_std = jnp.full((action_size,), jnp.log(jnp.asarray(init_std, dtype)), dtype)
    return ExplorerState(log_std=log_std, adam=_ADAM.init(log_std))


def reinforce_loss(log_std: jax.Array, offsets: jax.Array, advantages: jax.Array) -> jax.Array:
    """The reference's REINFORCE objective on the perturbations ε [N, act] with advantages [N]."""

    def log_prob(ls: jax.Array) -> jax.Array:
        # ε·exp(−log σ), not ε/σ: XLA rewrites a/exp(b) as a·exp(−b) in a one-device compile but
        # not always in a multi-device one, which would change a sharded sweep's bits.
        scaled = offsets * jnp.exp(-ls)
        return jnp.sum(-0.5 * scaled**2 - ls - 0.5 * jnp.log(2 * jnp.pi), axis=-1)

    ratio = jnp.exp(log_prob(log_std) - jax.lax.stop_gradient(log_prob(log_std)))
    return -jnp.mean(advantages * ratio)


def update_explorer(
    state: ExplorerState, offsets: jax.Array, advantages: jax.Array, learning_rate: jax.Array
) -> ExplorerState:
    """One Adam step (lr `learning_rate`) on log σ."""
    grad = jax.grad(reinforce_loss)(state.log_std, offsets, advantages)
    direction, adam = _ADAM.update(grad, state.adam, state.log_std)
    return ExplorerState(log_std=state.log_std - learning_rate * direction, adam=adam)
