"""The DeVine surrogate and its gradient (docs/algorithm.md#surrogate-and-gradient).

L(θ') = (1/N) Σ_i w_i ⟨μ_θ'(S_i) − A_orig,i, δ_i⟩ with w_i = Â_i/‖δ_i‖² and
δ_i = A_test,i − A_orig,i (all L·dim A entries of the window). Its value is ≈ 0 at θ' = θ; its
gradient there is g = (1/N) Σ_i w_i J_iᵀ δ_i, the linear model of the advantage along each
perturbation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env

from tdpo_jax import devine
from tdpo_jax.config import HParams, TDPOConfig
from tdpo_jax.devine import DeVineBatch
from tdpo_jax.policy import Params, apply_policy


def sample_weights(batch: DeVineBatch) -> jax.Array:
    """w_i = c_i·Â_i/‖δ_i‖² [N]; 0 where δ_i = 0 (a zero perturbation carries no information)."""
    delta = batch.perturbed_actions - batch.base_actions
    delta_sq = jnp.sum(delta**2, axis=(1, 2))
    safe = jnp.where(delta_sq > 0, delta_sq, 1.0)
    return jnp.where(delta_sq > 0, batch.sample_weight * batch.advantage / safe, 0.0)


def surrogate(params: Params, batch: DeVineBatch) -> jax.Array:
    """L(θ'), the mean over the N rows of w_i ⟨μ_θ'(S_i) − A_orig,i, δ_i⟩."""
    delta = batch.perturbed_actions - batch.base_actions
    change = apply_policy(params, batch.obs) - batch.base_actions
    return jnp.mean(sample_weights(batch) * jnp.sum(change * delta, axis=(1, 2)))


surrogate_gradient = jax.grad(surrogate)
"""g = ∇_θ' L(θ')|_θ, a parameter pytree."""


def devine_gradient(
    env: Env,
    params: Params,
    key: jax.Array,
    config: TDPOConfig,
    hparams: HParams,
    log_std: jax.Array | None = None,
) -> tuple[Params, DeVineBatch]:
    """The DeVine surrogate gradient of `params` on any Brax env.

    Samples one iteration's DeVine batch (`config.perturbation` selects the reference estimator or
    the coverage estimator of Theorem 3.1) and differentiates the surrogate. In coverage mode with
    a deterministic env and initial state, as σ → 0 this equals ∇_θ Σ_t γ^t r_t.

    Args:
      env: any Brax env.
      params: policy parameters θ.
      key: PRNG key (branch times, offsets, initial states).
      config, hparams: TDPO settings.
      log_std: [act] log σ; defaults to log(hparams.init_exploration_std) on every action dim.
    Returns:
      (g, the DeVineBatch it came from).
    """
    if log_std is None:
        dtype = jax.tree.leaves(params)[0].dtype
        log_std = jnp.full((env.action_size,), jnp.log(hparams.init_exploration_std), dtype)
    batch = devine.sample(env, params, log_std, key, config, hparams)
    return surrogate_gradient(params, batch), batch
