"""`python -m tdpo_jax.evaluate`: score a saved policy on a registered env; print and write JSON."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Literal

from tdpo_jax.cli import enable_x64, parse_args, parse_env_options, run_or_exit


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
    """Discount γ of the payoff (default: the env's metric, `tdpo_jax.scoring.env_metric`: its
    tdpo_defaults' payoff_discount, else discount)."""
    json: Path | None = None
    """Write the results as JSON here."""
    plot: Path | None = None
    """Save a trajectory plot (PNG) of the first episode here."""
    x64: bool = False
    """Compute in float64, as the reference does."""
    env_option: tuple[str, ...] = ()
    """Environment config overrides as KEY=VALUE (e.g. --env-option solver_iterations=100)."""
    policy_kind: Literal["auto", "mlp", "transformed"] = "auto"
    """'mlp': our policy (output = action); 'transformed': a baseline's policy with its action
    squash/scale and observation normalisation (`tdpo_jax.baselines.saved_policy`); 'auto':
    'transformed' if the file has `transform.*` keys."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.evaluate`; exits 2 with one line on bad input."""
    args = parse_args(EvaluateArgs, argv, "python -m tdpo_jax.evaluate", EvaluateArgs.__doc__)
    enable_x64(args.x64)
    results = run_or_exit(lambda: _run(args))
    print(json.dumps(results, indent=2))


def _run(args: EvaluateArgs) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp

    from tdpo_jax import envs
    from tdpo_jax.evaluate import evaluate_policy, load_for_env, plot_episode
    from tdpo_jax.files import write_atomic
    from tdpo_jax.policy import check_policy_fits
    from tdpo_jax.rundir.directory import check_output_file
    from tdpo_jax.scoring import scoring_for

    if args.episodes < 1:
        raise ValueError(f"--episodes must be ≥ 1, got {args.episodes}")
    for flag, path in (("--json", args.json), ("--plot", args.plot)):
        if path is not None:
            check_output_file(path, flag)  # before any work
    if not args.policy.is_file():
        raise FileNotFoundError(f"policy file {str(args.policy)!r} does not exist")
    env = envs.make(args.env, **parse_env_options(args.env_option))
    params, env = load_for_env(args.policy, env, args.policy_kind)
    check_policy_fits(params, env.observation_size, env.action_size, args.env)
    scoring = scoring_for(env, args.episodes, args.seed, args.horizon, args.discount, args.env)
    dtype = jnp.zeros(()).dtype
    params = jax.tree.map(lambda x: x.astype(dtype), params)
    key = jax.random.PRNGKey(args.seed)
    results: dict[str, Any] = {"env": args.env, "policy": str(args.policy), "seed": args.seed}
    results.update(
        evaluate_policy(env, params, key, scoring.episodes, scoring.horizon, scoring.discount)
    )
    results["dtype"] = str(dtype)
    if args.json:
        write_atomic(args.json, json.dumps(results, indent=2) + "\n")
    if args.plot:
        plot_episode(env, params, scoring.reset_keys()[0], scoring.horizon, args.plot)
    return results
