"""The one score every method gets: `tdpo_jax.evaluate`'s normalised discounted payoff.

(1−γ)/(1−γ^T) · mean_i Σ_{t<T} γ^t r_t of the greedy (deterministic) policy from the reset keys
`jax.random.split(PRNGKey(seed), episodes)`: the same fixed initial states for TDPO and every
baseline, and the same numbers as `python -m tdpo_jax.evaluate --seed S --episodes N`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.base import Env

from tdpo_jax.baselines.saved_policy import PolicyTransform, PolicyTransformEnv
from tdpo_jax.iteration import normalizer
from tdpo_jax.policy import Params
from tdpo_jax.rollout import rollout


class ScoringSpec(NamedTuple):
    """What a score means: horizon T, discount γ and the fixed initial states."""

    horizon: int
    discount: float
    episodes: int = 64
    seed: int = 0


def scoring_spec(env: Env, episodes: int = 64, seed: int = 0, **overrides: float) -> ScoringSpec:
    """T and γ of the env's own comparison setting.

    γ is the env config's `discount` where it has one (Table 3's γ, which the baselines train
    with and payoffs are compared at) rather than a TDPO training default that may differ.

    Raises:
      ValueError: the env names no horizon or discount and none is passed.
    """
    defaults = getattr(env, "tdpo_defaults", {})
    config_discount = getattr(getattr(env, "config", None), "discount", None)
    horizon = overrides.get("horizon") or defaults.get("horizon")
    discount = overrides.get("discount") or config_discount or defaults.get("discount")
    if horizon is None or discount is None:
        raise ValueError(f"{type(env).__name__} names no horizon/discount: pass both")
    return ScoringSpec(int(horizon), float(discount), episodes, seed)


def action_bound(env: Env) -> float:
    """The env's action limit β: baselines act in [−1, 1], scaled by this to env units.

    Pendulums clip the torque at `config.max_torque`; Brax's control tasks act in [−1, 1].
    """
    return float(getattr(getattr(env, "config", None), "max_torque", 1.0))


def make_scorer(
    env: Env, spec: ScoringSpec, squash: str | None = None
) -> Callable[[Params, tuple | None], jax.Array]:
    """A pure `score(params, arrays) -> []`: jit it, vmap it over seeds.

    Args:
      env: the env as given (actions in env units).
      spec: horizon, γ and the fixed initial states.
      squash: None scores a raw TDPO policy; otherwise the static part of a `PolicyTransform`,
        whose arrays `(action_scale, obs_mean, obs_std)` are then `score`'s second argument
        (traced, so a normaliser that changes during training does not recompile).
    """
    keys = jax.random.split(jax.random.PRNGKey(spec.seed), spec.episodes)

    def score(params: Params, arrays: tuple | None = None) -> jax.Array:
        if (squash is None) != (arrays is None):
            raise ValueError(f"squash={squash!r} needs transform arrays, and only then")
        scored = (
            env if squash is None else PolicyTransformEnv(env, PolicyTransform(squash, *arrays))
        )

        def one(key: jax.Array) -> jax.Array:
            result = rollout(scored, params, key, horizon=spec.horizon, discount=spec.discount)
            return result.discounted_return

        returns = jax.vmap(one)(keys)
        scale = normalizer(jnp.asarray(spec.discount, returns.dtype), spec.horizon)
        return scale * jnp.mean(returns)

    return score


def transform_arrays(transform: PolicyTransform) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The traced part of a transform, as `make_scorer`'s `score` takes it."""
    return transform.action_scale, transform.obs_mean, transform.obs_std


def score_once(
    env: Env, spec: ScoringSpec, params: Params, transform: PolicyTransform | None
) -> float:
    """Host helper: one final policy's score (compiles once per call)."""
    score = make_scorer(env, spec, None if transform is None else transform.squash)
    arrays = None if transform is None else transform_arrays(transform)
    return float(jax.jit(score)(params, arrays))
