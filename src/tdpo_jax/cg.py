"""Conjugate gradient with a fixed budget, jittable and vmappable
(docs/algorithm.md#conjugate-gradient).

A solver takes an operator (a matvec on flat vectors) and returns the solution plus a `CGInfo`, as
in Lineax. The loop is a `lax.scan` over the budget with an early-exit mask: once a lane has
converged its iterate stops changing, so vmapped lanes with different conditioning stay correct.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

# reference xpo.py:2614-2666: if ‖g‖² < 1e-20 the solution is taken to be 0.
_ZERO_RHS_SQ = 1e-20


class CGInfo(NamedTuple):
    """Diagnostics of one solve."""

    iterations: jax.Array  # []  A-products used
    residual_sq_init: jax.Array  # []  ‖b‖² (reference log: payoff_residual_sq_init)
    residual_sq_final: jax.Array  # []  ‖b − A x‖² by the recurrence (payoff_residual_sq_final)
    xAx: jax.Array  # []  xᵀAx, computed as bᵀx − rᵀx as the reference does
    converged: jax.Array  # []  bool: ‖r‖ < tol (or b ≈ 0)


class _CGState(NamedTuple):
    x: jax.Array
    r: jax.Array
    p: jax.Array
    r_sq: jax.Array
    active: jax.Array
    iterations: jax.Array


def conjugate_gradient(
    matvec: Callable[[jax.Array], jax.Array],
    b: jax.Array,
    max_iterations: int,
    tol: jax.Array | float,
) -> tuple[jax.Array, CGInfo]:
    """Solves A x = b for symmetric positive-definite A, from x₀ = 0.

    Stops after `max_iterations` products or once ‖r‖² < tol² after a step (the reference's rule:
    the first step is always taken unless ‖b‖² < 1e-20, which returns x = 0).

    Args:
      matvec: v ↦ A v on vectors shaped like b.
      b: [P] right-hand side.
      max_iterations: budget of A-products (static).
      tol: absolute residual-norm tolerance.
    Returns:
      (x [P], CGInfo).
    """
    b_sq = jnp.vdot(b, b)
    tol_sq = jnp.asarray(tol, b.dtype) ** 2
    init = _CGState(
        x=jnp.zeros_like(b),
        r=b,
        p=b,
        r_sq=b_sq,
        active=b_sq >= _ZERO_RHS_SQ,
        iterations=jnp.zeros((), jnp.int32),
    )

    def body(state: _CGState, _: None) -> tuple[_CGState, None]:
        ap = matvec(state.p)
        p_ap = jnp.vdot(state.p, ap)
        # A non-positive curvature means A is not SPD along p: stop instead of dividing by it.
        active = state.active & (p_ap > 0)
        alpha = jnp.where(active, state.r_sq / jnp.where(active, p_ap, 1.0), 0.0)
        x = state.x + alpha * state.p
        r = state.r - alpha * ap
        r_sq = jnp.vdot(r, r)
        beta = r_sq / jnp.where(state.r_sq > 0, state.r_sq, 1.0)
        p = jnp.where(active, r + beta * state.p, state.p)
        new = _CGState(
            x=x,
            r=jnp.where(active, r, state.r),
            p=p,
            r_sq=jnp.where(active, r_sq, state.r_sq),
            active=active & (r_sq >= tol_sq),
            iterations=state.iterations + active.astype(jnp.int32),
        )
        return new, None

    final, _ = jax.lax.scan(body, init, None, length=max_iterations)
    info = CGInfo(
        iterations=final.iterations,
        residual_sq_init=b_sq,
        residual_sq_final=final.r_sq,
        xAx=jnp.vdot(b, final.x) - jnp.vdot(final.r, final.x),
        converged=(final.r_sq < tol_sq) | (b_sq < _ZERO_RHS_SQ),
    )
    return final.x, info
