"""Why TDPO does not move on Brax's inverted_pendulum (E7): the DeVine gradient against the payoff.

At TDPO's initial policy (output gain 1e-3: ≈ zero action), samples one DeVine batch (512 pairs,
window 10, σ 0.1, T 200, γ 0.99), prints how many pairs carry a non-zero advantage, then scores
the greedy policy (64 fixed initial states, T 200, γ 0.99) at θ ± ε·ĝ (ĝ the unit surrogate
gradient) and θ + ε·r (r a random unit direction) for a few ε. Writes the numbers as JSON.

Usage: python experiments/e7_gradient_probe.py \
    --json experiments/results/compare/e7_inverted_pendulum/gradient_probe.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import brax.envs
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from tdpo_jax.baselines.scoring import make_scorer
from tdpo_jax.config import for_env
from tdpo_jax.iteration import init_train_state
from tdpo_jax.scoring import Scoring
from tdpo_jax.surrogate import devine_gradient


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    env = brax.envs.get_environment("inverted_pendulum", backend="mjx")
    settings = {"horizon": 200, "discount": 0.99, "num_pairs": 512, "window": 10,
                "init_exploration_std": 0.1}  # fmt: skip
    config, hparams = for_env(env, **settings)
    params = init_train_state(env=env, config=config, key=jax.random.PRNGKey(0),
                              hparams=hparams).params  # fmt: skip
    grad_fn = jax.jit(lambda p, k: devine_gradient(env, p, k, config, hparams))
    gradient, batch = grad_fn(params, jax.random.PRNGKey(1))
    advantage, times = np.asarray(batch.advantage), np.asarray(batch.branch_time)
    steps = np.asarray(batch.base_steps)
    flat, unravel = ravel_pytree(params)
    direction = ravel_pytree(gradient)[0]
    direction = direction / jnp.linalg.norm(direction)
    random = jax.random.normal(jax.random.PRNGKey(7), flat.shape)
    random = random / jnp.linalg.norm(random)
    score = jax.jit(make_scorer(env, Scoring(horizon=200, discount=0.99, episodes=64, seed=0)))
    payoff = float(score(params, None))
    rows = []
    for eps in (1e-3, 1e-2, 3e-2, 1e-1, 3e-1):
        row = {"eps": eps, "along_g": float(score(unravel(flat + eps * direction), None)),
               "against_g": float(score(unravel(flat - eps * direction), None)),
               "random": float(score(unravel(flat + eps * random), None))}  # fmt: skip
        rows.append(row)
        print(f"ε {eps:g}: J(θ+εĝ) {row['along_g']:.4f}  J(θ) {payoff:.4f}  "
              f"J(θ−εĝ) {row['against_g']:.4f}  J(θ+εr) {row['random']:.4f}")  # fmt: skip
    result = {
        "env": "brax:inverted_pendulum (mjx)", "settings": settings, "payoff": payoff,
        "base_steps_mean": float(steps.mean()), "pairs_before_done": float(np.mean(times < steps)),
        "nonzero_advantage": float(np.mean(np.abs(advantage) > 1e-6)),
        "advantage_mean": float(advantage.mean()), "advantage_std": float(advantage.std()),
        "device": jax.devices()[0].device_kind, "rows": rows,
    }  # fmt: skip
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}))
    args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
