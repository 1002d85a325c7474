"""Compare TDPO with the baselines on one env at equal env-step budgets.

    python -m tdpo_jax.compare --env pendulum --methods tdpo,ppo,td3,trpo --seeds 8 \\
        --env-steps 1000000 --out runs/compare_pendulum

Every method trains `--seeds` seeds (seeds 0..S−1; vmapped for TDPO and rejax's TD3/PPO, one
after the other for Brax PPO and sb3 TRPO) for `--env-steps` env steps each, and every policy is
scored with the same metric: `tdpo_jax.evaluate`'s normalised discounted payoff of the greedy
policy on `--episodes` fixed initial states (`--eval-seed`). Writes, under DIR, one
`<method>_seed<k>.json` (method, seed, env_steps, final_payoff, the curve against env steps and
wall time, settings) and `.npz` policy per method and seed, as each method finishes, and
`comparison.png` (payoff against env steps and wall time, 1000-sample bootstrap bands).
Baselines need `pip install -e ".[baselines]"`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import jax

from tdpo_jax.baselines import settings as method_table

_ADAPTERS = {
    "tdpo": ("tdpo_jax.baselines.tdpo_method", "train_tdpo"),
    "ppo": ("tdpo_jax.baselines.brax_ppo", "train_brax_ppo"),
    "trpo": ("tdpo_jax.baselines.sb3_trpo", "train_sb3_trpo"),
}


@dataclasses.dataclass(frozen=True)
class CompareArgs:
    """Train TDPO and baselines on one env at equal env-step budgets; score all alike."""

    env: str
    """Registered env name, or brax:NAME for a Brax task (then pass --horizon and --discount:
    TDPO trains at them too)."""
    methods: str = "tdpo,ppo,td3,trpo"
    """Comma-separated: tdpo, ppo (Brax), td3 (rejax), trpo (sb3-contrib), rejax_ppo."""
    seeds: int = 8
    """Seeds 0..S−1 per method."""
    env_steps: int = 1_000_000
    """Env-step budget per seed (TDPO: rounded up to whole iterations, as train's
    --num-timesteps)."""
    out: Path = Path("runs/compare")
    """Output directory."""
    num_evals: int = 10
    """Scores along the curve (plus the initial policy)."""
    episodes: int = 64
    """Fixed initial states of the score."""
    eval_seed: int = 0
    """Seed of the score's initial states (as `python -m tdpo_jax.evaluate --seed`)."""
    horizon: int | None = None
    """Score horizon T (default: the env's)."""
    discount: float | None = None
    """Score discount γ (default: the env's payoff metric, `tdpo_jax.scoring.env_metric`: its
    tdpo_defaults' payoff_discount, e.g. Table 3's γ, else discount)."""
    option: tuple[str, ...] = ()
    """Method settings as METHOD.KEY=VALUE, e.g. ppo.reward_scaling=0.001 tdpo.discount=0.95."""
    env_option: tuple[str, ...] = ()
    """Env config overrides as KEY=VALUE."""
    x64: bool = False
    """Compute in float64."""


def parse_method_options(options: tuple[str, ...], methods: list[str]) -> dict[str, dict]:
    """{method: {key: value}} from METHOD.KEY=VALUE strings (values parsed as Python literals)."""
    from tdpo_jax.config import parse_env_options

    known = method_table.METHODS
    parsed: dict[str, dict[str, Any]] = {m: {} for m in known}
    for option in options:
        name, dot, rest = option.partition(".")
        if not dot or name not in known or "=" not in rest:
            raise ValueError(
                f"bad --option {option!r}: expected METHOD.KEY=VALUE with METHOD in {known}"
            )
        parsed[name].update(parse_env_options((rest,)))
    return {m: parsed[m] for m in methods}  # options of methods not run are ignored


def make_env(name: str, env_options: tuple[str, ...]) -> Any:
    """Our registered env, or `brax:NAME` for one of Brax's own control tasks."""
    from tdpo_jax import envs
    from tdpo_jax.config import parse_env_options

    overrides = parse_env_options(env_options)
    if name.startswith("brax:"):
        import brax.envs

        return brax.envs.get_environment(name.removeprefix("brax:"), **overrides)
    return envs.make(name, **overrides)


def run_method(method: str, env: Any, args: CompareArgs, spec: Any, options: dict) -> list:
    """Trains `method` on all seeds and returns its `MethodRun`s."""
    import importlib

    seeds = list(range(args.seeds))
    settings = method_table.method_settings(method, args.env, options)
    if method in ("td3", "rejax_ppo"):
        from tdpo_jax.baselines.rejax_agents import train_rejax

        name = "td3" if method == "td3" else "ppo"
        runs = train_rejax(name, env, seeds, args.env_steps, spec, settings, args.num_evals, print)
        for run in runs:
            run.method = method
        return runs
    module, function = _ADAPTERS[method]
    train = getattr(importlib.import_module(module), function)
    return train(env, seeds, args.env_steps, spec, settings, args.num_evals, print)


def compare(args: CompareArgs) -> list[dict[str, Any]]:
    """Runs every method, writes its JSON files as it finishes, then the plot; returns records."""
    from tdpo_jax.baselines.plot import plot_comparison
    from tdpo_jax.scoring import scoring_for

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for method in methods:
        method_table.method_settings(method, args.env, {})  # unknown names fail before training
    if args.seeds < 1 or args.env_steps < 1 or args.num_evals < 1:
        raise ValueError("--seeds, --env-steps and --num-evals must be ≥ 1")
    options = parse_method_options(args.option, methods)
    env = make_env(args.env, args.env_option)
    spec = scoring_for(
        env, args.episodes, args.eval_seed, args.horizon, args.discount, env_name=args.env
    )
    extra = {
        "env": args.env,
        "env_options": list(args.env_option),
        "budget_env_steps": args.env_steps,
        "scoring": spec._asdict(),
        # every method trains on the default device, on purpose: a like-for-like wall-time
        # comparison (TDPO's seeds are not sharded here, as the baselines' runs are not)
        "device": jax.devices()[0].device_kind,
    }
    records = []
    for method in methods:
        for run in run_method(method, env, args, spec, options[method]):
            path = run.save(args.out, extra)
            records.append(json.loads(path.read_text()))
            print(f"{method} seed {run.seed}: final payoff {run.final_payoff:+.4f} → {path}")
    plot_comparison(records, args.out / "comparison.png", args.env)
    return records
