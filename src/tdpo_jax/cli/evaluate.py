"""`python -m tdpo_jax.evaluate`: score a saved policy on a registered env; print and write JSON."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Literal

from tdpo_jax.cli import enable_x64, parse_args, parse_env_options, run_or_exit


@dataclasses.dataclass(frozen=True)
class EvaluateArgs:
    """Evaluate a saved policy (.npz, ours or a reference agent) on a registered environment."""

    env: str
    """Registered environment name (any: leg, pendulum, …)."""
    policy: Path
    """Policy .npz with PyTorch-layout keys (fc1.weight, …), as `tdpo_jax.policy.save_policy`,
    or a training run's checkpoint directory, <run>/checkpoint/<iteration> (its policy then)."""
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


class NonFiniteScoreError(ValueError):
    """The policy's score is NaN or inf: the simulation diverged on some initial state."""

    exit_status = 3  # the command's exit status (tdpo_jax.cli)


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.evaluate`; exits 2 with one line on bad input, 3 when
    the score is not finite (nothing written)."""
    args = parse_args(EvaluateArgs, argv, "python -m tdpo_jax.evaluate", EvaluateArgs.__doc__)
    enable_x64(args.x64)
    results = run_or_exit(lambda: _run(args))
    print(json.dumps(results, indent=2))


def check_finite_score(results: dict[str, Any], episodes: int) -> None:
    """Raises NonFiniteScoreError unless every number of the results is finite (a diverging
    simulation gives NaN or inf, which is neither a score nor standard JSON)."""
    bad = sorted(k for k, v in results.items() if isinstance(v, float) and not math.isfinite(v))
    if bad:
        raise NonFiniteScoreError(
            f"the score is not finite ({bad[0]} = {results[bad[0]]}): the simulation diverged "
            f"(NaN or inf rewards or states) on at least one of the {episodes} initial states; "
            "nothing was written"
        )


def _run(args: EvaluateArgs) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp

    from tdpo_jax import envs
    from tdpo_jax.config import check_horizon
    from tdpo_jax.evaluate import evaluate_policy, load_for_env, plot_episode
    from tdpo_jax.fields import check_seed
    from tdpo_jax.files import write_atomic
    from tdpo_jax.policy import check_policy_fits
    from tdpo_jax.rundir.directory import check_output_file
    from tdpo_jax.scoring import scoring_for

    if args.episodes < 1:
        raise ValueError(f"--episodes must be ≥ 1, got {args.episodes}")
    check_seed(args.seed)
    if not args.policy.exists():
        raise FileNotFoundError(f"policy file {str(args.policy)!r} does not exist")
    env = envs.make(args.env, **parse_env_options(args.env_option))
    params, env = load_for_env(args.policy, env, args.policy_kind)
    check_policy_fits(params, env.observation_size, env.action_size, args.env)
    scoring = scoring_for(env, args.episodes, args.seed, args.horizon, args.discount, args.env)
    check_horizon(env, scoring.horizon, args.env, "--horizon")
    for flag, path in (("--json", args.json), ("--plot", args.plot)):
        if path is not None:
            check_output_file(path, flag)  # once every input is checked, before any work
    dtype = jnp.zeros(()).dtype
    params = jax.tree.map(lambda x: x.astype(dtype), params)
    key = jax.random.PRNGKey(args.seed)
    results: dict[str, Any] = {"env": args.env, "policy": str(args.policy), "seed": args.seed}
    results.update(
        evaluate_policy(env, params, key, scoring.episodes, scoring.horizon, scoring.discount)
    )
    results["dtype"] = str(dtype)
    check_finite_score(results, args.episodes)
    if args.json:
        write_atomic(args.json, json.dumps(results, indent=2) + "\n")
    if args.plot:
        plot_episode(env, params, scoring.reset_keys()[0], scoring.horizon, args.plot)
    return results
