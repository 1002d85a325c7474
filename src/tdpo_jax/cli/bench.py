"""`python -m tdpo_jax.bench`: raw env ceilings, TDPO phases, seeds vmapped, Brax PPO; tables."""

from __future__ import annotations

import json

from tdpo_jax.cli import enable_x64, parse_args, run_or_exit


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.bench`; prints tables, optionally writes JSON."""
    from tdpo_jax.bench import BenchSettings

    args = parse_args(BenchSettings, argv, "python -m tdpo_jax.bench", BenchSettings.__doc__)
    enable_x64(args.x64)
    from tdpo_jax.bench import format_tables, run_bench, validate_settings
    from tdpo_jax.files import write_atomic
    from tdpo_jax.rundir.directory import check_output_file

    run_or_exit(lambda: validate_settings(args))
    if args.json is not None:
        run_or_exit(lambda: check_output_file(args.json, "--json"))  # before anything is timed

    def save(result: dict) -> None:
        if args.json is not None:
            write_atomic(args.json, json.dumps(result, indent=2))

    result = run_or_exit(lambda: run_bench(args, save=save))
    save(result)
    print(format_tables(result))
