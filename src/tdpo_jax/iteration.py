"""One TDPO iteration as a pure function over a single `TrainState` pytree
(docs/algorithm.md#one-iteration).

sample (DeVine) → surrogate gradient g → CG on A = H₂ + λI (+ (C₁/C₂)H₁) → α_max → line search →
explorer update → metrics. `make_iteration` closes over the static config and env only; the
hyper-parameters are an argument, so seeds × hyper-parameters vmap in one compile.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.base import Env
from jax.flatten_util import ravel_pytree

from tdpo_jax import counter, curvature, devine, explorer, guard, rollout_kernel
from tdpo_jax.cg import CGInfo, conjugate_gradient
from tdpo_jax.config import HParams, TDPOConfig
from tdpo_jax.counter import Counter64
from tdpo_jax.explorer import ExplorerState
from tdpo_jax.line_search import line_search
from tdpo_jax.policy import Params, init_policy
from tdpo_jax.surrogate import surrogate_gradient
from tdpo_jax.trust_region import max_step_scale


class TrainState(NamedTuple):
    """Everything that changes during training (checkpoint it, vmap it over seeds)."""

    params: Params
    explorer: ExplorerState
    key: jax.Array  # PRNG key of the next iteration
    iteration: jax.Array  # []  int32
    env_steps: Counter64  # every simulated step: base + perturbed + line search
    counted_steps: Counter64  # base-trajectory steps only (the reference's x-axis)
    consecutive_rejections: jax.Array  # []  int32, iterations rejected in a row (tdpo_jax.guard)


class IterationMetrics(NamedTuple):
    """Per-iteration diagnostics (reference TensorBoard names in comments)."""

    normalized_payoff: jax.Array  # []  (1−γ_p)/(1−γ_p^T)·mean η_base at γ_p = payoff_discount
    # (default γ; the env's own metric, as `evaluate` scores it) (reference: reward)
    undiscounted_return: jax.Array  # []  mean Σ_t r_t of the base runs (monitor.csv r)
    exploration_std: jax.Array  # [act]  σ used for this iteration's samples
    advantage_mean: jax.Array  # []
    advantage_std: jax.Array  # []
    gradient_norm: jax.Array  # []  ‖g‖
    cg_iterations: jax.Array  # []
    cg_residual_sq_init: jax.Array  # []  (payoff_residual_sq_init)
    cg_residual_sq_final: jax.Array  # []  (payoff_residual_sq_final)
    cg_converged: jax.Array  # []  bool
    max_step_scale: jax.Array  # []  α_max
    line_search_coef: jax.Array  # []  chosen c (line_search_coeff)
    step_scale: jax.Array  # []  c·α_max
    w2: jax.Array  # []  (c·α)²·xᵀAx (w2_val)
    predicted_gain: jax.Array  # []  c·α·gᵀx (policy_adv)
    line_search_gain: jax.Array  # []  normalised mean payoff of the chosen c minus that of c = 0
    rejected: jax.Array  # []  bool, the update held a non-finite value and was not applied
    consecutive_rejections: jax.Array  # []  int32, rejections in a row up to this iteration
    nonfinite_mask: jax.Array  # []  int32, tdpo_jax.guard.NONFINITE_* bits (0: all finite)
    env_steps: Counter64
    counted_steps: Counter64


def normalizer(discount: jax.Array, horizon: int) -> jax.Array:
    """(1−γ)/(1−γ^T): turns a discounted sum into a discount-weighted mean per step."""
    return (1.0 - discount) / (1.0 - discount**horizon)


def steps_per_iteration(config: TDPOConfig, action_size: int) -> int:
    """Simulated env steps of one iteration (the env_steps increment)."""
    searched = config.line_search_num_coefs * config.line_search_states if config.line_search else 0
    return (devine.num_rollouts(config, action_size) + searched) * config.horizon


def init_train_state(env: Env, config: TDPOConfig, key: jax.Array, hparams: HParams) -> TrainState:
    """Reference initial policy (docs/algorithm.md#policy), log σ = log σ₀, zero counters."""
    key_policy, key_run = jax.random.split(key)
    obs_size = env.observation_size
    if not isinstance(obs_size, int):
        raise ValueError(f"TDPO needs a flat observation; {type(env).__name__} has {obs_size!r}")
    params = init_policy(key_policy, obs_size, env.action_size, config.hidden_sizes)
    dtype = jax.tree.leaves(params)[0].dtype
    return TrainState(
        params=params,
        explorer=explorer.init_explorer(env.action_size, hparams.init_exploration_std, dtype),
        key=key_run,
        iteration=jnp.zeros((), jnp.int32),
        env_steps=counter.zero_counter(),
        counted_steps=counter.zero_counter(),
        consecutive_rejections=jnp.zeros((), jnp.int32),
    )


def solve_direction(
    params: Params, batch: devine.DeVineBatch, config: TDPOConfig, hparams: HParams
) -> tuple[jax.Array, jax.Array, CGInfo]:
    """Surrogate gradient g and the CG solution x of A x = g, A = H₂ + λI (+ (C₁/C₂)H₁).

    Returns:
      (g [P], x [P], CGInfo), flat in `ravel_pytree(params)` order.
    """
    flat_grad, _ = ravel_pytree(surrogate_gradient(params, batch))
    operator = curvature.tdpo_operator(params, batch.obs, hparams, config.use_sensitivity)
    direction, info = conjugate_gradient(
        operator, flat_grad, config.cg_max_iterations, hparams.cg_residual_tol
    )
    return flat_grad, direction, info


def make_iteration(
    env: Env, config: TDPOConfig
) -> Callable[[TrainState, HParams], tuple[TrainState, IterationMetrics]]:
    """Returns the pure `iteration(state, hparams) -> (state, metrics)`."""
    if rollout_kernel.uses_kernel(config, env):
        rollout_kernel.lane_model(env)  # refuses an env the kernel cannot run, before tracing
    increment = steps_per_iteration(config, env.action_size)

    def iteration(state: TrainState, hparams: HParams) -> tuple[TrainState, IterationMetrics]:
        # The surrogate, the curvature products and CG must not run on TF32 matmuls
        # (docs/algorithm.md#precision).
        with jax.default_matmul_precision("highest"):
            return _iteration(state, hparams)

    def _iteration(state: TrainState, hparams: HParams) -> tuple[TrainState, IterationMetrics]:
        key, key_sample, key_search = jax.random.split(state.key, 3)
        log_std = state.explorer.log_std
        batch = devine.sample(env, state.params, log_std, key_sample, config, hparams)
        flat_grad, direction, cg_info = solve_direction(state.params, batch, config, hparams)
        alpha = max_step_scale(cg_info.xAx, hparams)
        scale_norm = normalizer(hparams.discount, config.horizon)
        search_payoffs = None
        if config.line_search:
            params, search = line_search(
                env, state.params, direction, alpha, key_search, config, hparams
            )
            coef = search.best_coef
            mean_payoffs = jnp.mean(search.payoffs, axis=1)
            search_gain = scale_norm * (mean_payoffs[search.best_index] - mean_payoffs[0])
            search_payoffs = search.payoffs
        else:
            flat, unravel = ravel_pytree(state.params)
            coef = jnp.ones((), flat.dtype)
            params = unravel(flat + alpha * direction)
            search_gain = jnp.zeros((), flat.dtype)
        new_explorer = state.explorer
        if config.adaptive_exploration and config.perturbation == "reference":
            # 'alive' pairs carry c_i = P(t < A_i): the same weighting keeps this expectation too
            advantage = batch.advantage
            if config.branch_sampling == "alive":
                advantage = batch.sample_weight * advantage
            new_explorer = explorer.update_explorer(
                state.explorer, batch.offset, advantage, hparams.explorer_lr
            )
        # --- non-finite guard (tdpo_jax.guard): a NaN/inf anywhere rejects the whole update ---
        nonfinite = guard.nonfinite_mask(
            sample=batch,
            direction=(flat_grad, direction, cg_info.xAx, alpha),
            search=search_payoffs,
            update=(params, new_explorer),
        )
        params, new_explorer = guard.keep_if_finite(
            nonfinite, (state.params, state.explorer), (params, new_explorer)
        )
        rejected = nonfinite != 0
        rejections = jnp.where(rejected, state.consecutive_rejections + 1, 0).astype(jnp.int32)
        # --- end of the non-finite guard ---
        env_steps = counter.add(state.env_steps, increment)
        counted_steps = counter.add(state.counted_steps, jnp.sum(batch.base_steps))
        step = coef * alpha
        # The logged payoff is the env's metric, whose γ may differ from the training γ.
        payoff_discount = (
            hparams.discount if config.payoff_discount is None else config.payoff_discount
        )
        metrics = IterationMetrics(
            normalized_payoff=normalizer(payoff_discount, config.horizon)
            * jnp.mean(batch.base_discounted_return),
            undiscounted_return=jnp.mean(batch.base_undiscounted_return),
            exploration_std=jnp.exp(log_std),
            advantage_mean=jnp.mean(batch.advantage),
            advantage_std=jnp.std(batch.advantage),
            gradient_norm=jnp.sqrt(cg_info.residual_sq_init),
            cg_iterations=cg_info.iterations,
            cg_residual_sq_init=cg_info.residual_sq_init,
            cg_residual_sq_final=cg_info.residual_sq_final,
            cg_converged=cg_info.converged,
            max_step_scale=alpha,
            line_search_coef=coef,
            step_scale=step,
            w2=step**2 * cg_info.xAx,
            predicted_gain=step * jnp.vdot(flat_grad, direction),
            line_search_gain=search_gain,
            rejected=rejected,
            consecutive_rejections=rejections,
            nonfinite_mask=nonfinite,
            env_steps=env_steps,
            counted_steps=counted_steps,
        )
        new_state = TrainState(
            params=params,
            explorer=new_explorer,
            key=key,
            iteration=state.iteration + 1,
            env_steps=env_steps,
            counted_steps=counted_steps,
            consecutive_rejections=rejections,
        )
        return new_state, metrics

    return iteration
