"""`python -m tdpo_jax.sweep`: seeds × hyper-parameter grid as one vmapped program; a table."""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
from pathlib import Path

from tdpo_jax.cli import enable_x64, parse_args, parse_env_options, run_or_exit
from tdpo_jax.files import write_atomic


@dataclasses.dataclass(frozen=True)
class SweepArgs:
    """Train every seed × hyper-parameter combination as one vmapped program; print a table."""

    env: str
    """Registered environment name."""
    grid: tuple[str, ...] = ()
    """Swept float settings as NAME=V1,V2,... (e.g. --grid cg_damping=0.1,2 discount=0.99,0.995;
    a repeated --grid adds to the earlier ones, a setting named twice is refused)."""
    seeds: int = 2
    """Seeds per grid point (0 .. seeds−1)."""
    iterations: int = 100
    """TDPO iterations per lane."""
    set: tuple[str, ...] = ()
    """Fixed TDPO settings for every lane as NAME=VALUE (e.g. --set num_pairs=64; a repeated --set
    adds to the earlier ones)."""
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
        if name in grid:
            raise ValueError(f"--grid names {name!r} twice; give all its values in one NAME=V1,V2")
        try:
            grid[name] = [float(v) for v in values.split(",") if v]
        except ValueError:
            raise ValueError(f"--grid {item!r}: every value must be a number") from None
    return grid


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.sweep`; exits 2 with one line on bad input, 130 / 143
    after SIGINT / SIGTERM (the curves reported so far printed and written to --json)."""
    args = parse_args(SweepArgs, argv, "python -m tdpo_jax.sweep")
    enable_x64(args.x64)
    from tdpo_jax import envs
    from tdpo_jax.config import check_horizon, for_env
    from tdpo_jax.rundir.directory import check_output_file
    from tdpo_jax.rundir.signals import run_stoppable
    from tdpo_jax.sweep import format_table, grid_points, run_sweep

    progress: LaneProgress | None = None

    def prepare():
        nonlocal progress
        grid = parse_grid(args.grid)
        if args.seeds < 1 or args.iterations < 1 or args.progress_every < 0:
            raise ValueError(
                f"--seeds {args.seeds} and --iterations {args.iterations} must be ≥ 1, "
                f"--progress-every {args.progress_every} ≥ 0"
            )
        if args.seeds > 2**32:
            raise ValueError(f"--seeds {args.seeds}: valid: at most 2**32 (seeds 0 … 2**32 − 1)")
        env = envs.make(args.env)
        settings = parse_env_options(args.set, flag="--set")
        config, _ = for_env(env, **settings)
        check_horizon(env, config.horizon, args.env)
        points = grid_points(grid, list(range(args.seeds)))
        for values in ({k: v for k, v in p.items() if k != "seed"} for p in points[:: args.seeds]):
            try:  # every grid value, named in the message if it is bad (as run_sweep does)
                for_env(env, **settings, **values)
            except ValueError as error:
                raise ValueError(f"--grid {values}: {error}") from None
        if args.json is not None:
            check_output_file(args.json, "--json")  # once every input is checked
        progress = LaneProgress(points) if args.progress_every else None
        return env, grid, settings

    env, grid, settings = run_or_exit(prepare)

    def sweep():
        return run_sweep(
            env, grid, list(range(args.seeds)), args.iterations, devices=args.devices,
            progress_fn=progress, progress_every=max(args.progress_every, 1), **settings,
        )  # fmt: skip

    def on_stop(reason: str) -> None:
        partial = (progress or LaneProgress([])).partial(args.iterations, reason)
        print(format_partial(partial))
        if args.json is not None:
            write_atomic(args.json, json.dumps(partial))
            print(f"the curves so far are in {args.json}")

    result = run_or_exit(lambda: run_stoppable(sweep, on_stop, "keeping the curves so far"))
    print(format_table(result))
    print(
        f"{result['lanes']} lanes × {args.iterations} iterations in "
        f"{result['compile_and_run_s']:.1f} s (compile included) on {result['device']}"
    )
    if args.json is not None:
        run_or_exit(lambda: write_atomic(args.json, json.dumps(result)))


class LaneProgress:
    """Collects the per-lane host callbacks: each lane's payoff curve so far (for a sweep that
    is stopped), and one printed line per iteration once every lane reported it."""

    def __init__(self, points: list[dict]) -> None:
        self.points = points
        self.lanes = len(points)
        self.payoffs: dict[int, list[float]] = {}
        self.curves: list[list[tuple[int, float]]] = [[] for _ in points]

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        iteration = int(metrics["train/iteration"])
        payoff = metrics["train/normalized_payoff"]
        if "train/lane" in metrics:
            self.curves[int(metrics["train/lane"])].append((iteration, payoff))
        payoffs = self.payoffs.setdefault(iteration, [])
        payoffs.append(payoff)
        if len(payoffs) == self.lanes:
            del self.payoffs[iteration]
            print(
                f"it {iteration:6d} | {self.lanes} lanes | payoff best {max(payoffs):+.5g}, "
                f"median {statistics.median(payoffs):+.5g}, worst {min(payoffs):+.5g}",
                flush=True,
            )

    def partial(self, iterations: int, reason: str) -> dict:
        """What a stopped sweep keeps: every lane's settings and its curve so far."""
        points = []
        for point, curve in zip(self.points, self.curves, strict=True):
            curve = sorted(curve)
            points.append({**point, "reported_iterations": [i for i, _ in curve],
                           "payoffs": [_finite(p) for _, p in curve]})  # fmt: skip
        return {"interrupted": reason, "iterations": iterations, "lanes": self.lanes,
                "points": points}  # fmt: skip


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def format_partial(partial: dict) -> str:
    """The stopped sweep's lanes: each one's settings and its last reported payoff."""
    lines = [f"stopped by {partial['interrupted']}: the lanes' payoff at their last report"]
    for point in partial["points"]:
        settings = ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in point.items()
            if k not in ("reported_iterations", "payoffs")
        )
        if point["reported_iterations"]:
            last, payoff = point["reported_iterations"][-1], point["payoffs"][-1]
            shown = "non-finite" if payoff is None else f"{payoff:+.5g}"
            lines.append(f"  {settings}: iteration {last}/{partial['iterations']}, payoff {shown}")
        else:
            lines.append(f"  {settings}: no report yet")
    return "\n".join(lines)
