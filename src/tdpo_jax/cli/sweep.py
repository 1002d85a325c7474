"""`python -m tdpo_jax.sweep`: seeds × hyper-parameter grid as one vmapped program; a table."""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
from pathlib import Path

from tdpo_jax.cli import enable_x64, parse_args, parse_env_options, run_or_exit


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
    """Write the full result (every lane's payoff curve) to this JSON file (checked first)."""
    progress_every: int = 10
    """Print the lanes' payoff every this many iterations while the sweep runs (0: never)."""
    x64: bool = False
    """Compute in float64."""
    devices: int | None = None
    """Local devices the lanes are split over (default: all of `jax.local_devices()`; each lane
    gets the same bits on any count)."""


def parse_grid(items: tuple[str, ...]) -> dict[str, list[float]]:
    """NAME=V1,V2,... strings → {name: [floats]}."""
    grid = {}
    for item in items:
        name, sep, values = item.partition("=")
        if not sep:
            raise ValueError(f"--grid {item!r} is not NAME=V1,V2,...")
        try:
            grid[name] = [float(v) for v in values.split(",") if v]
        except ValueError:
            raise ValueError(f"--grid {item!r}: every value must be a number") from None
    return grid


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.sweep`; exits 2 with one line on bad input."""
    args = parse_args(SweepArgs, argv, "python -m tdpo_jax.sweep")
    enable_x64(args.x64)
    from tdpo_jax import envs
    from tdpo_jax.files import write_atomic
    from tdpo_jax.rundir.directory import check_output_file
    from tdpo_jax.sweep import format_table, run_sweep

    def sweep():
        grid = parse_grid(args.grid)
        if args.seeds < 1 or args.iterations < 1 or args.progress_every < 0:
            raise ValueError(
                f"--seeds {args.seeds} and --iterations {args.iterations} must be ≥ 1, "
                f"--progress-every {args.progress_every} ≥ 0"
            )
        if args.json is not None:
            check_output_file(args.json, "--json")
        env = envs.make(args.env)
        settings = parse_env_options(args.set, flag="--set")
        lanes = args.seeds * math.prod(len(v) for v in grid.values())
        progress = LaneProgress(lanes) if args.progress_every else None
        return run_sweep(
            env, grid, list(range(args.seeds)), args.iterations, devices=args.devices,
            progress_fn=progress, progress_every=max(args.progress_every, 1), **settings,
        )  # fmt: skip

    result = run_or_exit(sweep)
    print(format_table(result))
    print(
        f"{result['lanes']} lanes × {args.iterations} iterations in "
        f"{result['compile_and_run_s']:.1f} s (compile included) on {result['device']}"
    )
    if args.json is not None:
        write_atomic(args.json, json.dumps(result))


class LaneProgress:
    """Collects the per-lane host callbacks of one iteration; prints one line once all came."""

    def __init__(self, lanes: int) -> None:
        self.lanes = lanes
        self.payoffs: dict[int, list[float]] = {}

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        iteration = int(metrics["train/iteration"])
        payoffs = self.payoffs.setdefault(iteration, [])
        payoffs.append(metrics["train/normalized_payoff"])
        if len(payoffs) == self.lanes:
            del self.payoffs[iteration]
            print(
                f"it {iteration:6d} | {self.lanes} lanes | payoff best {max(payoffs):+.5g}, "
                f"median {statistics.median(payoffs):+.5g}, worst {min(payoffs):+.5g}",
                flush=True,
            )
