"""`python -m tdpo_jax.evaluate`: score a saved policy on a registered env; print and write JSON."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import tyro

from tdpo_jax.cli import enable_x64, parse_env_options, run_or_exit


@dataclasses.dataclass(frozen=True)
class EvaluateArgs:
    """Evaluate a saved policy (.npz, ours or a reference agent) on a registered environment."""

    env: str
    """Registered environment name (any: leg, pendulum, …)."""
    policy: Path
    """Policy .npz with PyTorch-layout keys (fc1.weight, …), as `tdpo_jax.policy.save_policy`."""
    episodes: int = 64
    """Number of initial states (reset keys split from PRNGKey(seed))."""
    seed: int = 0
    """Seed of the initial states."""
    horizon: int | None = None
    """Rollout length T (default: the env's tdpo_defaults['horizon'])."""
    discount: float | None = None
    """Discount γ of the payoff (default: the env's tdpo_defaults['discount'])."""
    json: Path | None = None
    """Write the results as JSON here."""
    plot: Path | None = None
    """Save a trajectory plot (PNG) of the first episode here."""
    x64: bool = False
    """Compute in float64, as the reference does."""
    env_option: tuple[str, ...] = ()
    """Environment config overrides as KEY=VALUE (e.g. --env-option solver_iterations=100)."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.evaluate`; exits 2 with one line on bad input."""
    args = tyro.cli(
        EvaluateArgs, args=argv, prog="python -m tdpo_jax.evaluate",
        description=EvaluateArgs.__doc__,
    )  # fmt: skip
    enable_x64(args.x64)
    results = run_or_exit(lambda: _run(args))
    print(json.dumps(results, indent=2))


def _run(args: EvaluateArgs) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp

    from tdpo_jax import envs
    from tdpo_jax.evaluate import (
        check_policy_fits,
        evaluate_policy,
        horizon_and_discount,
        plot_episode,
    )
    from tdpo_jax.policy import load_policy

    if args.episodes < 1:
        raise ValueError(f"--episodes must be ≥ 1, got {args.episodes}")
    if not args.policy.is_file():
        raise FileNotFoundError(f"policy file {str(args.policy)!r} does not exist")
    env = envs.make(args.env, **parse_env_options(args.env_option))
    params = load_policy(args.policy)
    check_policy_fits(params, env, args.env)
    horizon, discount = horizon_and_discount(env, args.horizon, args.discount, args.env)
    dtype = jnp.zeros(()).dtype
    params = jax.tree.map(lambda x: x.astype(dtype), params)
    key = jax.random.PRNGKey(args.seed)
    results: dict[str, Any] = {"env": args.env, "policy": str(args.policy), "seed": args.seed}
    results.update(evaluate_policy(env, params, key, args.episodes, horizon, discount))
    results["dtype"] = str(dtype)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    if args.plot:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot_episode(env, params, jax.random.split(key, args.episodes)[0], horizon, args.plot)
    return results
