"""TDPO on the stand-up pendulum family: vmapped training runs that keep every iteration metric.

    python experiments/pendulum_tdpo.py --env pendulum --seeds 4 --iterations 300 \
        --set discount=0.99 --grid cg_damping=0.01,0.1 --out experiments/results/x.json

Like `python -m tdpo_jax.sweep` (seeds × float settings in one jitted vmap), but it keeps all
`IterationMetrics` curves (σ, line-search coefficient, CG residuals, step sizes, ...) and scores
every lane's final policy with the env's own metric (`tdpo_jax.evaluate`: 64 initial states of
PRNGKey(0), the env's T and γ), so runs trained with another discount stay comparable.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from tdpo_jax import envs
from tdpo_jax.cli import parse_env_options
from tdpo_jax.config import HParams, for_env
from tdpo_jax.evaluate import env_metric, evaluate_policy
from tdpo_jax.iteration import init_train_state, normalizer, steps_per_iteration
from tdpo_jax.rollout import rollout
from tdpo_jax.sweep import grid_points
from tdpo_jax.train import make_chunk

EVAL_EPISODES = 64
# Curves kept per lane (every k-th iteration), so a JSON of many long runs stays small.
CURVE_POINTS = 200
CURVE_FIELDS = (
    "normalized_payoff",
    "exploration_std",
    "advantage_std",
    "gradient_norm",
    "cg_iterations",
    "cg_residual_sq_final",
    "max_step_scale",
    "line_search_coef",
    "step_scale",
    "predicted_gain",
    "line_search_gain",
)


def lane_hparams(base: HParams, points: list[dict[str, Any]]) -> HParams:
    """HParams with one leading lane axis: each point's swept values, the base elsewhere."""
    dtype = jnp.zeros(()).dtype
    return HParams(
        **{
            name: jnp.array([p.get(name, getattr(base, name)) for p in points], dtype)
            for name in HParams._fields
        }
    )


def make_evaluator(env, horizon: int, discount: float):
    """Lanes of params → [lanes] normalised payoff on `evaluate`'s fixed initial states."""
    states = jax.random.split(jax.random.PRNGKey(0), EVAL_EPISODES)
    scale = normalizer(discount, horizon)

    def one(params):
        returns = jax.vmap(
            lambda k: rollout(env, params, k, horizon=horizon, discount=discount).discounted_return
        )(states)
        return scale * jnp.mean(returns)

    return jax.jit(jax.vmap(one))


def train_lanes(
    env_name: str,
    settings: dict[str, Any],
    grid: dict[str, list[float]],
    seeds: list[int],
    iterations: int,
    eval_every: int = 10,
) -> dict[str, Any]:
    """Trains seeds × grid in one vmapped program, scoring every lane every `eval_every` its."""
    env = envs.make(env_name)
    config, base = for_env(env, **settings)
    points = grid_points(grid, seeds)
    hparams = lane_hparams(base, points)
    keys = jnp.stack([jax.random.PRNGKey(p["seed"]) for p in points])
    horizon, discount = env_metric(env)
    evaluate = make_evaluator(env, horizon, discount)
    state = jax.vmap(lambda k, h: init_train_state(env, config, k, h))(keys, hparams)
    eval_curve = [np.asarray(evaluate(state.params))]
    chunk = jax.jit(jax.vmap(make_chunk(env, config, eval_every)))
    chunks, train_s, done = [], 0.0, 0
    while done < iterations:
        start = time.perf_counter()
        state, metrics = chunk(state, hparams)
        jax.block_until_ready(state)
        train_s += time.perf_counter() - start
        chunks.append(jax.device_get(metrics))
        eval_curve.append(np.asarray(evaluate(state.params)))
        done += eval_every
    host = jax.tree.map(lambda *xs: np.concatenate(xs, axis=1), *chunks)
    for lane, point in enumerate(points):
        params = jax.tree.map(lambda x, i=lane: x[i], state.params)
        stats = evaluate_policy(env, params, jax.random.PRNGKey(0), EVAL_EPISODES, horizon,
                                discount)  # fmt: skip
        point["final_eval_payoff"] = stats["normalized_discounted_payoff"]
    stride = max(1, done // CURVE_POINTS)
    curves = {
        name: np.asarray(getattr(host, name))[:, stride - 1 :: stride].tolist()
        for name in CURVE_FIELDS
    }
    return {
        "env": env_name,
        "settings": settings,
        "grid": grid,
        "config": dataclasses.asdict(config),
        "base_hparams": base._asdict(),
        "metric": {"horizon": horizon, "discount": discount, "episodes": EVAL_EPISODES},
        "iterations": done,
        "env_steps_per_iteration": steps_per_iteration(config, env.action_size),
        "eval_every": eval_every,
        "eval_curves": np.stack(eval_curve, axis=1).tolist(),  # [lanes, done/eval_every + 1]
        "curve_stride": stride,
        "points": points,
        "curves": curves,
        "train_s": train_s,
        "lanes": len(points),
        "device": "2-core CPU of the dev machine (shared)",
    }


def summary_lines(result: dict[str, Any]) -> list[str]:
    """One line per grid setting: mean ± std over seeds of the final evaluated payoff."""
    groups: dict[str, list[float]] = {}
    for point in result["points"]:
        label = ", ".join(f"{k}={point[k]:g}" for k in result["grid"]) or "-"
        groups.setdefault(label, []).append(point["final_eval_payoff"])
    return [
        f"{label:40s} {np.mean(v):+.4f} ± {np.std(v):.4f}  ({len(v)} seeds: "
        + " ".join(f"{x:+.3f}" for x in v)
        + ")"
        for label, v in groups.items()
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pendulum")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--set", nargs="*", default=[], help="fixed settings NAME=VALUE")
    parser.add_argument("--grid", nargs="*", default=[], help="swept floats NAME=V1,V2")
    parser.add_argument("--eval-every", type=int, default=10)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    grid = {}
    for item in args.grid:
        name, _, values = item.partition("=")
        grid[name] = [float(v) for v in values.split(",")]
    result = train_lanes(
        args.env,
        parse_env_options(tuple(args.set)),
        grid,
        list(range(args.seeds)),
        args.iterations,
        args.eval_every,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result))
    print(
        f"{args.env} {args.set} × {args.iterations} it, {result['lanes']} lanes in "
        f"{result['train_s']:.0f} s of training; final payoff (env metric):"
    )
    print("\n".join(summary_lines(result)))


if __name__ == "__main__":
    main()
