"""Command line of `python -m tdpo_jax.train` (the only module that reads argv or sets JAX flags).

Every TDPO setting is a flag generated from `TDPOConfig` and `HParams` (their docstrings become the
help), so the CLI cannot drift from the library. Unset flags take the env's `tdpo_defaults`, then
the reference's values.
"""

from __future__ import annotations

import ast
import dataclasses
import datetime
import json
import sys
import typing
from pathlib import Path
from typing import Annotated, Any

import tyro


@dataclasses.dataclass(frozen=True)
class RunArgs:
    """Train TDPO on a registered environment; writes metrics, plots and the policy to a run dir."""

    env: str
    """Registered environment name (the list: `python -m tdpo_jax.envs`)."""
    iterations: int = 100
    """TDPO iterations to run."""
    chunk: int = 10
    """Iterations per jitted chunk; progress is printed and metrics written between chunks."""
    seed: int = 0
    """PRNG seed of the policy initialisation and of all sampling."""
    run_dir: Path | None = None
    """Output directory (default: runs/<env>-seed<seed>-<timestamp>)."""
    x64: bool = False
    """Compute in float64, as the reference does (slower on GPUs)."""
    env_option: tuple[str, ...] = ()
    """Environment config overrides as KEY=VALUE (e.g. --env-option dt=0.01)."""
    checkpoint: bool = True
    """Save the final TrainState with orbax under <run_dir>/checkpoint."""


def _tdpo_flag_fields() -> list[tuple[str, Any, Any]]:
    """(name, Optional[type] with help, default None) for every TDPOConfig and HParams field."""
    from tdpo_jax.config import HParams, TDPOConfig, field_docs

    fields = []
    for cls in (TDPOConfig, HParams):
        hints, docs = typing.get_type_hints(cls), field_docs(cls)
        defaults = (
            {f.name: f.default for f in dataclasses.fields(cls)}
            if dataclasses.is_dataclass(cls)
            else cls._field_defaults
        )
        for name, hint in hints.items():
            help_text = f"{docs.get(name, '')} Default: the env's value, else {defaults[name]!r}."
            annotated = Annotated[hint | None, tyro.conf.arg(help=help_text)]
            fields.append((name, annotated, dataclasses.field(default=None)))
    return fields


TrainArgs = dataclasses.make_dataclass(
    "TrainArgs", _tdpo_flag_fields(), bases=(RunArgs,), frozen=True
)
TrainArgs.__doc__ = RunArgs.__doc__


def parse_env_options(options: tuple[str, ...]) -> dict[str, Any]:
    """KEY=VALUE strings → dict; values are Python literals where they parse, else strings."""
    parsed = {}
    for option in options:
        key, sep, value = option.partition("=")
        if not sep or not key:
            raise ValueError(f"--env-option {option!r} is not KEY=VALUE")
        try:
            parsed[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            parsed[key] = value
    return parsed


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.train`; exits 2 with a message on bad input."""
    args = tyro.cli(
        TrainArgs, args=argv, prog="python -m tdpo_jax.train", description=RunArgs.__doc__
    )
    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    try:
        _run(args)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)


def _run(args: Any) -> None:

    from tdpo_jax import envs
    from tdpo_jax.config import for_env
    from tdpo_jax.run import run_training
    from tdpo_jax.sharding import describe_devices, lane_mesh

    if args.iterations < 1 or args.chunk < 1:
        raise ValueError(f"--iterations {args.iterations} and --chunk {args.chunk} must be ≥ 1")
    env = envs.make(args.env, **parse_env_options(args.env_option))
    run_fields = {f.name for f in dataclasses.fields(RunArgs)}
    overrides = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(args)
        if f.name not in run_fields and getattr(args, f.name) is not None
    }
    config, hparams = for_env(env, **overrides)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = args.run_dir or Path("runs") / f"{args.env}-seed{args.seed}-{stamp}"
    devices = describe_devices(lane_mesh(config.lane_devices).devices.flat)
    print(f"tdpo_jax: env {args.env} on {devices}, run dir {run_dir}")
    print("config: " + json.dumps(dataclasses.asdict(config)))
    print("hparams: " + json.dumps(hparams._asdict()))
    run_training(
        config,
        env,
        hparams,
        seed=args.seed,
        num_iterations=args.iterations,
        chunk_size=args.chunk,
        run_dir=run_dir,
        env_name=args.env,
        env_options=parse_env_options(args.env_option),
        save_checkpoint=args.checkpoint,
    )


if __name__ == "__main__":
    main()


@dataclasses.dataclass(frozen=True)
class SweepArgs:
    """Train every seed × hyper-parameter combination as one vmapped program; print a table."""

    env: str
    """Registered environment name."""
    grid: tuple[str, ...] = ()
    """Swept float settings as NAME=V1,V2,... (e.g. --grid cg_damping=0.1,2 discount=0.99,0.995)."""
    seeds: int = 2
    """Seeds per grid point (0 .. seeds−1)."""
    iterations: int = 100
    """TDPO iterations per lane."""
    set: tuple[str, ...] = ()
    """Fixed TDPO settings for every lane as NAME=VALUE (e.g. --set num_pairs=64)."""
    json: Path | None = None
    """Write the full result (every lane's payoff curve) to this JSON file."""
    x64: bool = False
    """Compute in float64."""
    devices: int | None = None
    """Local devices the lanes are split over (default: all of `jax.local_devices()`)."""


def sweep_main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.sweep`."""
    args = tyro.cli(SweepArgs, args=argv, prog="python -m tdpo_jax.sweep")
    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    from tdpo_jax import envs
    from tdpo_jax.sweep import format_table, run_sweep

    try:
        grid = {}
        for item in args.grid:
            name, sep, values = item.partition("=")
            if not sep:
                raise ValueError(f"--grid {item!r} is not NAME=V1,V2,...")
            grid[name] = [float(v) for v in values.split(",") if v]
        if args.seeds < 1 or args.iterations < 1:
            raise ValueError(f"--seeds {args.seeds} and --iterations {args.iterations} must be ≥ 1")
        env = envs.make(args.env)
        result = run_sweep(
            env,
            grid,
            list(range(args.seeds)),
            args.iterations,
            devices=args.devices,
            **parse_env_options(args.set),
        )
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    print(format_table(result))
    print(
        f"{result['lanes']} lanes × {args.iterations} iterations in "
        f"{result['compile_and_run_s']:.1f} s (compile included) on {result['device']}"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(result))


def bench_main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.bench`; prints tables, optionally writes JSON."""
    from tdpo_jax.bench import BenchSettings

    args = tyro.cli(BenchSettings, args=argv, prog="python -m tdpo_jax.bench",
                    description=BenchSettings.__doc__)  # fmt: skip
    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    from tdpo_jax import envs
    from tdpo_jax.bench import format_tables, run_bench

    problems = []
    unknown = [name for name in args.envs if name not in envs.registered()]
    if unknown:
        problems.append(f"unknown env(s) {unknown}; valid: {', '.join(envs.registered())}")
    bad = {name: getattr(args, name) for name in ("raw_steps", "repeats", "seeds", "ppo_lanes")}
    bad = {name: n for name, n in {**bad, "lanes": min(args.lanes, default=0)}.items() if n < 1}
    if bad:
        problems.append(f"counts must be ≥ 1, got {bad}")
    local = jax.local_device_count()
    if any(not 1 <= count <= local for count in args.devices):
        problems.append(f"--devices {list(args.devices)}: valid counts are 1 … {local} (local)")
    from tdpo_jax.bench import SOLVER_LABELS

    for flag, given in (("--solvers", args.solvers), ("--train-solvers", args.train_solvers)):
        if not given or set(given) - set(SOLVER_LABELS):
            problems.append(f"{flag} takes {', '.join(SOLVER_LABELS)}, got {list(given)}")
    sections = [s for s in args.sections if s not in ("raw", "tdpo", "sweep", "ppo")]
    if sections or not args.sections:
        problems.append(f"--sections takes raw, tdpo, sweep and/or ppo, got {list(args.sections)}")
    if not unknown:  # every override must be valid for every env, before anything is timed
        try:
            overrides = parse_env_options(args.env_option)
            for name in args.envs:
                envs.make(name, **overrides)
        except ValueError as error:
            problems.append(str(error))
    if problems:
        print("error: " + "; ".join(problems), file=sys.stderr)
        sys.exit(2)

    def save(result: dict) -> None:
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(result, indent=2))

    result = run_bench(args, save=save)
    save(result)
    print(format_tables(result))
