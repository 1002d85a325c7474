"""`python -m tdpo_jax.bench`: raw env ceilings, TDPO phases, seeds vmapped, Brax PPO; tables."""

from __future__ import annotations

import json

import tyro

from tdpo_jax.cli import enable_x64, run_or_exit


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.bench`; prints tables, optionally writes JSON."""
    from tdpo_jax.bench import BenchSettings

    args = tyro.cli(BenchSettings, args=argv, prog="python -m tdpo_jax.bench",
                    description=BenchSettings.__doc__)  # fmt: skip
    enable_x64(args.x64)
    from tdpo_jax.bench import format_tables, run_bench, validate_settings

    run_or_exit(lambda: validate_settings(args))

    def save(result: dict) -> None:
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(result, indent=2))

    result = run_or_exit(lambda: run_bench(args, save=save))
    save(result)
    print(format_tables(result))
