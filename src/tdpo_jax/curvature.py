"""Curvature products of the TDPO step: Wasserstein (H₂) and sensitivity (H₁) metrics
(docs/algorithm.md#curvature-wasserstein-and-sensitivity-products).

Both are Gauss–Newton matrices (1/N) Σ_i J_iᵀ J_i of a per-sample function of θ: the window's
actions μ_θ(S_i) for H₂, the action-to-observation Jacobians ∂μ_θ/∂s at S_i for H₁. A product is
one `jax.linearize` (J v) and its `jax.linear_transpose` (Jᵀ·): no matrix is materialised and no
second derivative of the loss is taken. Vectors are flat parameter vectors (`ravel_pytree` order).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from tdpo_jax.config import HParams
from tdpo_jax.policy import Params, apply_policy

MatVec = Callable[[jax.Array], jax.Array]


def gauss_newton_product(
    fn: Callable[[Params], jax.Array], params: Params, num_rows: int
) -> MatVec:
    """v ↦ (1/num_rows) Jᵀ J v with J = ∂ vec fn(θ)/∂θ at `params`, on flat vectors.

    Linearises once, so each product costs one forward-mode and one reverse-mode pass.
    """
    _, unravel = ravel_pytree(params)
    flat_params, _ = ravel_pytree(params)

    def flat_fn(flat: jax.Array) -> jax.Array:
        return fn(unravel(flat))

    _, jvp_fn = jax.linearize(flat_fn, flat_params)
    transpose_fn = jax.linear_transpose(jvp_fn, flat_params)

    def matvec(vector: jax.Array) -> jax.Array:
        (product,) = transpose_fn(jvp_fn(vector))
        return product / num_rows

    return matvec


def wasserstein_product(params: Params, obs: jax.Array) -> MatVec:
    """H₂ v = (1/N) Σ_i J_iᵀ J_i v, J_i = ∂ vec μ_θ(S_i)/∂θ, for obs S of shape [N, L, obs].

    Averaged over the N rows, not N·L (reference `average_over_rows=True`), and summed over the
    window steps and action dims.
    """
    return gauss_newton_product(lambda p: apply_policy(p, obs), params, obs.shape[0])


def policy_obs_jacobian(params: Params, obs: jax.Array) -> jax.Array:
    """G = ∂μ_θ(s)/∂s at every observation: [..., act, obs] for obs [..., obs]."""
    single = jax.jacfwd(apply_policy, argnums=1)
    flat_obs = obs.reshape(-1, obs.shape[-1])
    jac = jax.vmap(single, in_axes=(None, 0))(params, flat_obs)
    return jac.reshape(*obs.shape[:-1], *jac.shape[1:])


def sensitivity_product(params: Params, obs: jax.Array) -> MatVec:
    """H₁ v = (1/N) Σ_i (∂ vec G_i/∂θ)ᵀ (∂ vec G_i/∂θ) v, G_i = ∂μ_θ/∂s at S_i (C.8;
    docs/theory.md#the-sensitivity-term).

    The reference's obs2act_jac='exact' computes the same block-diagonal per-sample Jacobian.
    """
    return gauss_newton_product(lambda p: policy_obs_jacobian(p, obs), params, obs.shape[0])


def tdpo_operator(
    params: Params, obs: jax.Array, hparams: HParams, use_sensitivity: bool
) -> MatVec:
    """A v = H₂ v + λ v + (C₁/C₂) H₁ v, the CG operator (xpo.py:806-835).

    Damping λ (reference identity_stabilization) is added inside the operator, so ‖x‖_A used by the
    trust region includes it.
    """
    h2 = wasserstein_product(params, obs)
    h1 = sensitivity_product(params, obs) if use_sensitivity else None
    ratio = hparams.sensitivity_coef / hparams.wasserstein_coef

    def matvec(vector: jax.Array) -> jax.Array:
        product = h2(vector) + hparams.cg_damping * vector
        if h1 is not None:
            product = product + ratio * h1(vector)
        return product

    return matvec


def materialize(matvec: MatVec, size: int, dtype: jnp.dtype) -> jax.Array:
    """The dense matrix of a linear map (for tests and debugging only: O(P²) memory)."""
    return jax.vmap(matvec)(jnp.eye(size, dtype=dtype)).T
