"""The pure program one HPO lane runs: train, and score the policy on fixed initial states.

The objective has to compare trials whose discount differs, so it is not the training metric
(whose discounting and (1−γ)/(1−γ^T) normalisation use the trial's own γ). After each of the last
k iterations the greedy policy is rolled out from `episodes` fixed initial states (reset keys
`jax.random.split(PRNGKey(eval_seed), episodes)`, as `python -m tdpo_jax.evaluate --seed` draws
them) and scored by the normalised discounted payoff with the env's own horizon and discount
(`tdpo_jax.scoring`, the score evaluate and compare report).
The same states score every trial: a common-random-number objective, as noise-free as a stochastic
training allows (the paper ran Optuna on the mean of 3 fixed seeds since its TPE expects
non-noisy evaluations, C.10.3).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.base import Env

from tdpo_jax.config import HParams, TDPOConfig
from tdpo_jax.counter import Counter64
from tdpo_jax.iteration import init_train_state
from tdpo_jax.scoring import Scoring, score
from tdpo_jax.train import make_chunk


class TrialOutputs(NamedTuple):
    """What one lane returns (a leading lane axis under vmap)."""

    scores: jax.Array  # [k]  normalised discounted payoff after each of the last k iterations
    training_payoff: jax.Array  # [iterations]  the training metric (the trial's own γ)
    env_steps: Counter64  # simulated env steps of the whole training


def make_trial(
    env: Env, config: TDPOConfig, num_iterations: int, scoring: Scoring, scored_iterations: int
) -> Callable[[jax.Array, HParams], TrialOutputs]:
    """Pure `trial(key, hparams) -> TrialOutputs`: train `num_iterations`, score the last k.

    vmap it over (keys, hparams) lanes; `config` and `scoring` (the same for every trial:
    `tdpo_jax.scoring.scoring_for`) are static. k = `scored_iterations`: the policy after each of
    the last k iterations is scored.

    Raises:
      ValueError: k is not in 1 … num_iterations, or episodes < 1.
    """
    k = scored_iterations
    if not 1 <= k <= num_iterations:
        raise ValueError(f"scored iterations k={k} must be in 1 … iterations={num_iterations}")
    if scoring.episodes < 1:
        raise ValueError(f"scoring episodes must be ≥ 1, got {scoring.episodes}")
    unscored = num_iterations - k
    run_unscored = make_chunk(config=config, env=env, num_iterations=unscored) if unscored else None
    run_one = make_chunk(config=config, env=env, num_iterations=1)

    def trial(key: jax.Array, hparams: HParams) -> TrialOutputs:
        hparams = HParams(*(jnp.asarray(h) for h in hparams))
        state = init_train_state(config=config, env=env, key=key, hparams=hparams)
        payoffs = []
        if run_unscored is not None:
            state, metrics = run_unscored(state, hparams)
            payoffs.append(metrics.normalized_payoff)

        def scored_iteration(state, _):
            state, metrics = run_one(state, hparams)
            return state, (score(env, state.params, scoring), metrics.normalized_payoff[0])

        state, (scores, tail) = jax.lax.scan(scored_iteration, state, None, length=k)
        return TrialOutputs(scores, jnp.concatenate([*payoffs, tail]), state.env_steps)

    return trial
