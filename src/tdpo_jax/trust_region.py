"""Step size of the TDPO update: α_max and the line-search coefficients
(docs/algorithm.md#step-size-and-trust-region)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from tdpo_jax.config import HParams


def max_step_scale(xAx: jax.Array, hparams: HParams) -> jax.Array:
    """α_max = min(1/C₂, δ_max/‖x‖_A), ‖x‖_A = √(xᵀAx + 1e-20) (xpo.py:2160-2169).

    α_max·x maximises gᵀΔ − (C₂/2)ΔᵀAΔ, clipped to ‖Δ‖_A ≤ δ_max. This is the reference's rule; the
    paper's (docs/algorithm.md#step-size-and-trust-region) caps ½ΔᵀHΔ ≤ δ²_max instead, i.e. without
    the ½ and without λ in H.
    """
    norm = jnp.sqrt(xAx + 1e-20)
    return jnp.minimum(1.0 / hparams.wasserstein_coef, hparams.trust_region_radius / norm)


def line_search_coefficients(num_coefs: int, smallest: float = 1e-5) -> jax.Array:
    """Sorted coefficients {0} ∪ {e^{a·k}: k = 0..n−2}, a = ln(smallest)/(n−2) (train.py:84-88).

    For n = 9: 0, 1e-5, 5.179e-5, 2.683e-4, 1.389e-3, 7.197e-3, 3.728e-2, 0.19307, 1. Coefficient 0
    re-scores the current policy, so a bad step can be rejected.
    """
    if num_coefs < 2:
        raise ValueError(f"num_coefs={num_coefs}; need at least 2 (the coefficients 1 and 0)")
    if num_coefs == 2:
        return jnp.array([0.0, 1.0])
    rate = math.log(smallest) / (num_coefs - 2)
    coefs = [math.exp(rate * k) for k in range(num_coefs - 1)] + [0.0]
    return jnp.array(sorted(coefs))
