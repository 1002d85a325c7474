"""The baselines' side of the one score (`tdpo_jax.scoring`): policies with a transform.

A baseline's policy acts through an action squash and scale and an observation normalisation
(`saved_policy.PolicyTransform`); `make_scorer` scores it with `tdpo_jax.scoring.score` on the env
wrapped in that transform, so TDPO and every baseline get the same number as
`python -m tdpo_jax.evaluate --seed S --episodes N`.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
from brax.envs.base import Env

from tdpo_jax.baselines.saved_policy import PolicyTransform, PolicyTransformEnv
from tdpo_jax.policy import Params
from tdpo_jax.scoring import Scoring, score


def action_bound(env: Env) -> float:
    """The env's action limit β: baselines act in [−1, 1], scaled by this to env units.

    Pendulums clip the torque at `config.max_torque`; Brax's control tasks act in [−1, 1].
    """
    return float(getattr(getattr(env, "config", None), "max_torque", 1.0))


def make_scorer(
    env: Env, spec: Scoring, squash: str | None = None
) -> Callable[[Params, tuple | None], jax.Array]:
    """A pure `score(params, arrays) -> []`: jit it, vmap it over seeds.

    Args:
      env: the env as given (actions in env units).
      spec: horizon, γ and the fixed initial states (`tdpo_jax.scoring.scoring_for`).
      squash: None scores a raw TDPO policy; otherwise the static part of a `PolicyTransform`,
        whose arrays `(action_scale, obs_mean, obs_std)` are then `score`'s second argument
        (traced, so a normaliser that changes during training does not recompile).
    """

    def scorer(params: Params, arrays: tuple | None = None) -> jax.Array:
        if (squash is None) != (arrays is None):
            raise ValueError(f"squash={squash!r} needs transform arrays, and only then")
        scored = (
            env if squash is None else PolicyTransformEnv(env, PolicyTransform(squash, *arrays))
        )
        return score(scored, params, spec)

    return scorer


def transform_arrays(transform: PolicyTransform) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The traced part of a transform, as `make_scorer`'s `score` takes it."""
    return transform.action_scale, transform.obs_mean, transform.obs_std


def score_once(env: Env, spec: Scoring, params: Params, transform: PolicyTransform | None) -> float:
    """Host helper: one final policy's score (compiles once per call)."""
    scorer = make_scorer(env, spec, None if transform is None else transform.squash)
    arrays = None if transform is None else transform_arrays(transform)
    return float(jax.jit(scorer)(params, arrays))
