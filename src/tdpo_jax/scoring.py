"""The one score every tool reports: the normalised discounted payoff on fixed initial states.

    score = (1−γ)/(1−γ^T) · mean_i Σ_{t<T} γ^t r_t

of the greedy (deterministic) policy, rolled out from the reset keys
`jax.random.split(PRNGKey(seed), episodes)`. T and γ are the env's payoff metric (`env_metric`):
its `tdpo_defaults['horizon']`, and `tdpo_defaults['payoff_discount']` where the env is scored at
another discount than it trains at (the stand-up pendulums train at 1 − dt/τ and are scored at
Table 3's γ), else its training `discount`. `tdpo_jax.evaluate`, the HPO's trials, `compare` and
the baselines all score with `scoring_for` and `score`, so one policy gets one number everywhere.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.base import Env

from tdpo_jax.policy import Params
from tdpo_jax.rollout import RolloutResult, rollout


class Scoring(NamedTuple):
    """What a score means: horizon T, discount γ and the fixed initial states (static)."""

    horizon: int  # T of the scoring rollouts
    discount: float  # γ of the score
    episodes: int = 64  # initial states per score
    seed: int = 0  # reset keys: jax.random.split(PRNGKey(seed), episodes)

    def reset_keys(self) -> jax.Array:
        """[episodes] reset keys of the fixed initial states."""
        return jax.random.split(jax.random.PRNGKey(self.seed), self.episodes)


def env_metric(env: Env) -> tuple[int | None, float | None]:
    """(T, γ) of an env's own payoff metric, from its `tdpo_defaults` (None where it has none).

    γ is `payoff_discount` where the env trains with another discount than it is scored with (the
    stand-up pendulums train at 0.95 and are scored at Table 3's 0.99), else `discount`.
    """
    defaults = getattr(env, "tdpo_defaults", {})
    return defaults.get("horizon"), defaults.get("payoff_discount", defaults.get("discount"))


def scoring_for(
    env: Env,
    episodes: int = 64,
    seed: int = 0,
    horizon: int | None = None,
    discount: float | None = None,
    env_name: str = "the env",
) -> Scoring:
    """The scoring of `env`: the given horizon and discount, else the env's metric; checked.

    Raises:
      ValueError: neither given nor in the env's `tdpo_defaults` (a Brax task), or out of range.
    """
    metric_horizon, metric_discount = env_metric(env)
    horizon = metric_horizon if horizon is None else horizon
    discount = metric_discount if discount is None else discount
    if horizon is None or discount is None:
        raise ValueError(f"{env_name} has no tdpo_defaults: pass --horizon and --discount")
    if horizon < 1 or not 0.0 < discount <= 1.0:
        raise ValueError(f"need horizon ≥ 1 and 0 < discount ≤ 1, got {horizon}, {discount}")
    if episodes < 1:
        raise ValueError(f"scoring episodes must be ≥ 1, got {episodes}")
    return Scoring(int(horizon), float(discount), int(episodes), int(seed))


def rollouts(
    env: Env, params: Params, keys: jax.Array, horizon: int, discount: jax.Array | float
) -> RolloutResult:
    """Greedy rollouts of μ_θ from `env.reset(k)` for each of `keys`, vmapped ([episodes] …)."""
    return jax.vmap(lambda k: rollout(env, params, k, horizon=horizon, discount=discount))(keys)


def payoff_scale(discount: float, horizon: int) -> float:
    """(1−γ)/(1−γ^T), in float64: turns a discounted sum into a discount-weighted mean per step;
    its limit 1/T at γ = 1 (an undiscounted average)."""
    discount = float(discount)
    return 1.0 / horizon if discount == 1.0 else (1.0 - discount) / (1.0 - discount**horizon)


def score(env: Env, params: Params, scoring: Scoring) -> jax.Array:
    """The score [] of `params` on `env`: pure (jit it, vmap it over policies)."""
    result = rollouts(env, params, scoring.reset_keys(), scoring.horizon, scoring.discount)
    returns = result.discounted_return
    return jnp.asarray(payoff_scale(scoring.discount, scoring.horizon), returns.dtype) * jnp.mean(
        returns
    )
