"""Command lines of `python -m tdpo_jax.hpo` and `python -m tdpo_jax.export` (argv and JAX flags).

Part of the CLI layer with `cli.py`: only these two modules read argv or set JAX flags.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
from pathlib import Path
from typing import Annotated, Literal

import tyro

from tdpo_jax.config import parse_env_options


@dataclasses.dataclass(frozen=True)
class HpoArgs:
    """Search TDPO settings with Optuna (TPE); each batch of proposals × seeds is one program."""

    env: str
    """Registered environment name."""
    trials: int = 30
    """Finished trials the study should hold (a resumed study counts the ones it has)."""
    batch: int = 10
    """Proposals per batch; batch × seeds lanes train as one compiled vmapped program (the
    paper's Optuna runs: 10 proposals × 3 seeds a round, C.10.3)."""
    iterations: int = 100
    """TDPO iterations per trial (the budget every proposal gets)."""
    seeds: int = 3
    """Seeds per proposal, 0 … seeds−1, the same for every trial; the value is their mean."""
    space: tuple[str, ...] = ()
    """Searched settings as NAME=LOW:HIGH or NAME=V1,V2,... (a batch's proposals are grouped by
    their TDPOConfig values, one program per group; each value and group size compiles once).
    Default: discount, wasserstein_coef, trust_region_radius,
    cg_damping, init_exploration_std and explorer_lr over a factor 10 either side of the env's."""
    set: tuple[str, ...] = ()
    """Fixed TDPO settings for every trial as NAME=VALUE (e.g. --set num_pairs=64)."""
    objective: Literal["final", "best_last_k"] = "final"
    """'final': the score of the last policy; 'best_last_k': the best score of the last k."""
    last_k: int = 10
    """k of --objective best_last_k."""
    eval_episodes: int = 16
    """Fixed initial states each score averages over."""
    eval_seed: int = 0
    """Seed of those states (as `python -m tdpo_jax.evaluate --seed`)."""
    eval_discount: float | None = None
    """γ of the score (default: the env's)."""
    storage: Annotated[str | None, tyro.conf.arg(aliases=("--study",))] = None
    """Optuna storage URL, e.g. sqlite:///hpo.db (resumable); default: in memory."""
    study_name: str | None = None
    """Study name in the storage (default: tdpo-<env>)."""
    out_dir: Path | None = None
    """Where trials.json, best_config.json, best_trial.json, hpo_progress.png go
    (default: runs/hpo-<study name>)."""
    sampler_seed: int = 0
    """Seed of the TPE sampler."""
    enqueue_defaults: bool = True
    """Make the env's default settings the study's first trial (the paper's central guess)."""
    env_option: tuple[str, ...] = ()
    """Environment config overrides as KEY=VALUE."""
    x64: bool = False
    """Compute in float64."""


def hpo_main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.hpo`; exits 2 with a message on bad input."""
    args = tyro.cli(HpoArgs, args=argv, prog="python -m tdpo_jax.hpo", description=HpoArgs.__doc__)
    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    import optuna

    from tdpo_jax import envs
    from tdpo_jax.hpo import SearchSettings, run_search

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # one line per batch is ours
    study_name = args.study_name or f"tdpo-{args.env}"
    try:
        if args.storage is not None and "://" not in args.storage:
            raise ValueError(
                f"--storage {args.storage!r} is not a database URL; for SQLite: "
                f"sqlite:///{args.storage}"
            )
        if args.storage is not None and args.storage.startswith("sqlite:///"):
            Path(args.storage.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
        env_options = parse_env_options(args.env_option)
        settings = SearchSettings(
            env=args.env,
            env_options=env_options,
            iterations=args.iterations,
            seeds=args.seeds,
            objective=args.objective,
            last_k=args.last_k if args.objective == "best_last_k" else 1,
            eval_episodes=args.eval_episodes,
            eval_seed=args.eval_seed,
            eval_discount=args.eval_discount,
            fixed=parse_env_options(args.set),
            space=args.space,
            x64=args.x64,
            trials=args.trials,
            batch=args.batch,
            sampler_seed=args.sampler_seed,
            enqueue_defaults=args.enqueue_defaults,
            out_dir=args.out_dir or Path("runs") / f"hpo-{study_name}",
        )
        env = envs.make(args.env, **env_options)
        print(
            f"tdpo_jax.hpo: {args.env} on {jax.devices()[0].platform} "
            f"({jax.devices()[0].device_kind}); {args.batch} proposals × {args.seeds} seeds "
            f"per batch, {args.iterations} iterations each"
        )
        run_search(env, settings, args.storage, study_name)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)


@dataclasses.dataclass(frozen=True)
class ExportArgs:
    """Export a policy .npz as dependency-free C99 or ONNX, checked against apply_policy."""

    policy: Path
    """Policy .npz (a run's policy.npz or a reference agent; PyTorch layout fc1.weight, …)."""
    format: Literal["c", "onnx"]
    """'c': NAME.h + NAME.c (C99, static const float weights); 'onnx': NAME.onnx (jax2onnx)."""
    out: Path
    """Output directory."""
    name: str = "tdpo_policy"
    """C function and file name (a C identifier); the ONNX model's name and file stem."""
    check: bool = True
    """Run the export outside Python (C: the system cc; ONNX: onnxruntime) on random
    observations and compare with apply_policy (normwise relative error ≤ 1e-5)."""
    check_samples: int = 1000
    """Random observations of the check."""
    bench: bool = False
    """C only: time one call of the compiled function (cc -O2) and print ns per call."""
    json: Path | None = None
    """Write the check (and bench) results as JSON here."""


def export_main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.export`; exits 2 on bad input, 1 on a failed check."""
    args = tyro.cli(
        ExportArgs, args=argv, prog="python -m tdpo_jax.export", description=ExportArgs.__doc__
    )
    from tdpo_jax import export_check
    from tdpo_jax.export import export_policy
    from tdpo_jax.policy import load_policy, policy_shapes

    try:
        if not args.policy.is_file():
            raise FileNotFoundError(f"policy file {str(args.policy)!r} does not exist")
        if args.bench and args.format != "c":
            raise ValueError("--bench times the C export; use it with --format c")
        if args.check_samples < 1:
            raise ValueError(f"--check-samples must be ≥ 1, got {args.check_samples}")
        params = load_policy(args.policy)
        paths = export_policy(params, args.format, args.out, args.name)
    except (ValueError, FileNotFoundError, ImportError) as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    obs_size, action_size, hidden = policy_shapes(params)
    sizes = " → ".join(str(w) for w in (obs_size, *hidden, action_size))
    print(f"exported {args.policy} ({sizes}) as {', '.join(str(p) for p in paths)}")
    results: dict = {"policy": str(args.policy), "format": args.format}
    results["files"] = [str(path) for path in paths]
    if args.check:
        results["check"] = check = export_check.check_export(
            params, args.format, paths, args.check_samples
        )
        print(
            f"check on {check['samples']} random observations: max |Δaction| "
            f"{check['max_abs_error']:.3g}, normwise relative {check['max_rel_error']:.3g} "
            f"({'ok' if check['within_tolerance'] else 'FAILED'}, tolerance {check['tolerance']:g})"
        )
    if args.bench:
        with tempfile.TemporaryDirectory() as build_dir:
            binary = export_check.compile_harness(args.out, args.name, build_dir)
            results["bench"] = bench = export_check.bench_c(binary)
        print(
            f"one call ({bench['compiler_flags']}): CPU time {bench['cpu_ns_per_call_median']:.0f}"
            f" ns median (min {bench['cpu_ns_per_call_min']:.0f}), wall clock "
            f"{bench['wall_ns_per_call_median']:.0f} ns; "
            f"{100 * bench['cpu_fraction_of_250us_period']:.2f}% of a 250 µs (4 kHz) period"
        )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    if args.check and not results["check"]["within_tolerance"]:
        sys.exit(1)
