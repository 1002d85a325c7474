"""Why TDPO does not move on Brax's inverted_pendulum (E7): the DeVine gradient against the payoff.

At TDPO's initial policy (output gain 1e-3: ≈ zero action), samples one DeVine batch (512 pairs,
window 10, σ 0.1, T 200, γ 0.99), prints how many pairs carry a non-zero advantage, then scores
the greedy policy (64 fixed initial states, T 200, γ 0.99) at θ ± ε·ĝ (ĝ the unit surrogate
gradient) and θ + ε·r (r a random unit direction) for a few ε. Each row also has the odd part
(J(θ+εĝ) − J(θ−εĝ))/2, the linear term the gradient should make positive, and the even part
(J(θ+εĝ) + J(θ−εĝ))/2 − J(θ), the curvature along ĝ. `--branch-sampling` picks how the branch
times are drawn (TDPOConfig.branch_sampling); `--batches B` averages ĝ over B batches (keys
1..B); B more batches (keys B+1..2B) give the cosine between two independent estimates of that
size, a measure of the estimator's noise; `gradient_share` is each parameter array's share of
‖g‖²; each row's `push` is J(θ ± ε·e_b), e_b the output bias (a constant action shift). Writes
JSON.

Usage: python experiments/e7_gradient_probe.py [--branch-sampling alive] [--batches 8] \
    --json experiments/results/compare/e7_inverted_pendulum/gradient_probe.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import get_args

import brax.envs
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from tdpo_jax.baselines.scoring import make_scorer
from tdpo_jax.config import BranchSampling, for_env
from tdpo_jax.iteration import init_train_state
from tdpo_jax.scoring import Scoring
from tdpo_jax.surrogate import devine_gradient


def sample_gradients(grad_fn, params, keys: list[int]) -> tuple[jax.Array, dict]:
    """The mean flat gradient over one batch per key, and the batches' pair statistics."""
    flat_grads, stats = [], {"advantage": [], "times": [], "steps": [], "weight": []}
    for key in keys:
        gradient, batch = grad_fn(params, jax.random.PRNGKey(key))
        flat_grads.append(ravel_pytree(gradient)[0])
        for name, value in zip(stats, (batch.advantage, batch.branch_time, batch.base_steps,
                                       batch.sample_weight), strict=True):  # fmt: skip
            stats[name].append(np.asarray(value))
    return jnp.mean(jnp.stack(flat_grads), axis=0), {k: np.concatenate(v) for k, v in stats.items()}


def block_shares(params, flat_gradient: jax.Array) -> dict[str, float]:
    """Each parameter array's share of ‖g‖² (which layer the gradient lives in)."""
    tree = ravel_pytree(params)[1](flat_gradient)
    total = float(jnp.sum(flat_gradient**2))
    return {f"{layer}.{name}": float(jnp.sum(leaf**2)) / total
            for layer, leaves in tree.items() for name, leaf in leaves.items()}  # fmt: skip


def probe_rows(score, params, payoff: float, direction, random, push) -> list[dict]:
    """J at θ ± ε·ĝ, θ + ε·r and θ ± ε·e_b for each ε, with the odd and even parts along ĝ."""
    flat, unravel = ravel_pytree(params)
    rows = []
    for eps in (1e-3, 3e-3, 1e-2, 3e-2, 1e-1, 3e-1):
        row = {"eps": eps, "along_g": float(score(unravel(flat + eps * direction), None)),
               "against_g": float(score(unravel(flat - eps * direction), None)),
               "random": float(score(unravel(flat + eps * random), None))}  # fmt: skip
        row["odd"] = (row["along_g"] - row["against_g"]) / 2
        row["even"] = (row["along_g"] + row["against_g"]) / 2 - payoff
        row["push"] = [float(score(unravel(flat + sign * eps * push), None)) for sign in (1, -1)]
        rows.append(row)
        print(f"ε {eps:g}: J(θ+εĝ) {row['along_g']:.4f}  J(θ) {payoff:.4f}  "
              f"J(θ−εĝ) {row['against_g']:.4f}  J(θ+εr) {row['random']:.4f}")  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--branch-sampling", choices=get_args(BranchSampling), default="horizon")
    parser.add_argument("--batches", type=int, default=1, help="ĝ: the mean of B batches' g")
    args = parser.parse_args()
    env = brax.envs.get_environment("inverted_pendulum", backend="mjx")
    settings = {"horizon": 200, "discount": 0.99, "num_pairs": 512, "window": 10,
                "init_exploration_std": 0.1, "branch_sampling": args.branch_sampling}  # fmt: skip
    config, hparams = for_env(env, **settings)
    params = init_train_state(env=env, config=config, key=jax.random.PRNGKey(0),
                              hparams=hparams).params  # fmt: skip
    grad_fn = jax.jit(lambda p, k: devine_gradient(env, p, k, config, hparams))
    num = args.batches
    gradient, stats = sample_gradients(grad_fn, params, list(range(1, num + 1)))
    other, _ = sample_gradients(grad_fn, params, list(range(num + 1, 2 * num + 1)))
    direction = gradient / jnp.linalg.norm(gradient)
    self_cosine = float(direction @ other / jnp.linalg.norm(other))
    random = jax.random.normal(jax.random.PRNGKey(7), direction.shape)
    random = random / jnp.linalg.norm(random)
    basis = jax.tree.map(jnp.zeros_like, params)  # a constant action shift: the output bias
    basis["fc3_mu"]["bias"] = jnp.ones_like(basis["fc3_mu"]["bias"])
    score = jax.jit(make_scorer(env, Scoring(horizon=200, discount=0.99, episodes=64, seed=0)))
    payoff = float(score(params, None))
    rows = probe_rows(score, params, payoff, direction, random, ravel_pytree(basis)[0])
    advantage, steps = stats["advantage"], stats["steps"]
    result = {
        "env": "brax:inverted_pendulum (mjx)", "settings": settings, "batches": num,
        "payoff": payoff, "base_steps_mean": float(steps.mean()),
        "pairs_before_done": float(np.mean(stats["times"] < steps)),
        "nonzero_advantage": float(np.mean(np.abs(advantage) > 1e-6)),
        "advantage_mean": float(advantage.mean()), "advantage_std": float(advantage.std()),
        "sample_weight_mean": float(stats["weight"].mean()), "gradient_self_cosine": self_cosine,
        "gradient_share": block_shares(params, gradient),
        "device": jax.devices()[0].device_kind, "rows": rows,
    }  # fmt: skip
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}))
    args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
