"""`python -m tdpo_jax.sweep`: seeds × hyper-parameter grid as one vmapped program; a table.

With the flags of `cli.processes` it is one process of a group that splits the lanes over every
process's devices: process 0 prints the table and writes --json and --out-dir/sweep.json, each
process writes the lane files of its own lanes under --out-dir/lanes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
from pathlib import Path

from tdpo_jax.cli import enable_x64, parse_args, parse_env_options, run_or_exit
from tdpo_jax.cli.processes import GroupFlags, ProcessArgs, join, run_in_group, shared_settings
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
    out_dir: Path | None = None
    """Write lanes/lane-NNNN.json (a lane's point, summary and payoff curve), sweep.json (as
    --json) and table.txt here; in a group of processes each writes its own lanes' files."""
    progress_every: int = 10
    """Print the lanes' payoff every this many iterations while the sweep runs (0: never)."""
    x64: bool = False
    """Compute in float64."""
    devices: int | None = None
    """Local devices (of every process) the lanes are split over (default: all of
    `jax.local_devices()`; each lane gets the same bits on any count of devices and processes)."""
    processes: GroupFlags = ProcessArgs()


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
    grid = run_or_exit(lambda: _check(args))  # what needs no JAX: before joining a group
    join(args.processes)
    run_in_group(lambda: _sweep(args, grid))


def _check(args: SweepArgs) -> dict[str, list[float]]:
    grid = parse_grid(args.grid)
    if args.seeds < 1 or args.iterations < 1 or args.progress_every < 0:
        raise ValueError(
            f"--seeds {args.seeds} and --iterations {args.iterations} must be ≥ 1, "
            f"--progress-every {args.progress_every} ≥ 0"
        )
    if args.seeds > 2**32:
        raise ValueError(f"--seeds {args.seeds}: valid: at most 2**32 (seeds 0 … 2**32 − 1)")
    parse_env_options(args.set, flag="--set")
    return grid


def _sweep(args: SweepArgs, grid: dict[str, list[float]]) -> None:
    import jax

    from tdpo_jax import envs, processes, sharding
    from tdpo_jax.config import check_horizon, for_env
    from tdpo_jax.rundir.directory import check_output_dir, check_output_file
    from tdpo_jax.rundir.signals import run_stoppable
    from tdpo_jax.sweep import format_table, grid_points, run_sweep, write_lane_files

    processes.check_same(shared_settings(args, leave_out=("json", "out_dir")), "flags")
    leader = jax.process_index() == 0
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
    if args.json is not None and leader:  # once every input is checked
        check_output_file(args.json, "--json")
    if args.out_dir is not None:
        check_output_dir(args.out_dir, "--out-dir")
    here = sharding.process_lanes(len(points), sharding.lane_mesh(args.devices))
    prefix = f"process {jax.process_index()}: " if processes.joined() else ""
    progress = LaneProgress(points, here, prefix) if args.progress_every and here else None

    def sweep():
        return run_sweep(
            env, grid, list(range(args.seeds)), args.iterations, devices=args.devices,
            progress_fn=progress, progress_every=max(args.progress_every, 1), **settings,
        )  # fmt: skip

    def on_stop(reason: str) -> None:
        partial = (progress or LaneProgress([], [], prefix)).partial(args.iterations, reason)
        print(format_partial(partial))
        kept = []
        if args.out_dir is not None:  # each process its own lanes, as a finished sweep
            kept.append(str(write_partial_lane_files(partial, args.out_dir)))
        for path in (args.json, args.out_dir and args.out_dir / "sweep.json"):
            if path is not None and leader:
                write_atomic(path, json.dumps(partial))
                kept.append(str(path))
        if kept:
            print(f"the curves so far are in {' and '.join(kept)}")
        if partial["lanes_in_other_processes"]:
            where = f" (in their files under {args.out_dir / 'lanes'})" if args.out_dir else ""
            print(f"lanes {_ranges(partial['lanes_in_other_processes'])} are the other "
                  f"processes'{where}; this process holds lanes {_ranges(here)}")  # fmt: skip

    result = run_stoppable(sweep, on_stop, "keeping the curves so far")
    if args.out_dir is not None:
        write_lane_files(result, args.out_dir)
    if not leader:
        print(
            f"process {jax.process_index()} of {jax.process_count()}: lanes {_ranges(here)} "
            f"trained" + (f", written to {args.out_dir / 'lanes'}" if args.out_dir else "")
        )
        return
    table = format_table(result)
    print(table)
    print(
        f"{result['lanes']} lanes × {args.iterations} iterations in "
        f"{result['compile_and_run_s']:.1f} s (compile included) on {result['device']}"
    )
    if args.json is not None:
        write_atomic(args.json, json.dumps(result))
    if args.out_dir is not None:
        write_atomic(args.out_dir / "sweep.json", json.dumps(result))
        write_atomic(args.out_dir / "table.txt", table + "\n")


def _ranges(lanes: list[int]) -> str:
    """[0, 1, 2, 5] → '0-2, 5' (none: 'none')."""
    spans: list[list[int]] = []
    for lane in lanes:
        if spans and lane == spans[-1][1] + 1:
            spans[-1][1] = lane
        else:
            spans.append([lane, lane])
    return ", ".join(f"{a}-{b}" if b > a else f"{a}" for a, b in spans) or "none"


class LaneProgress:
    """Collects the per-lane host callbacks: each lane's payoff curve so far (for a sweep that
    is stopped), and one printed line per iteration once every lane reported it."""

    def __init__(self, points: list[dict], lanes: list[int], prefix: str = "") -> None:
        self.points = points  # every lane's point (of every process)
        self.here = lanes  # the lanes this process computes (all, with one process)
        self.lanes = len(lanes)
        self.prefix = prefix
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
                f"{self.prefix}it {iteration:6d} | {self.lanes} lanes | payoff best "
                f"{max(payoffs):+.5g}, median {statistics.median(payoffs):+.5g}, "
                f"worst {min(payoffs):+.5g}",
                flush=True,
            )

    def partial(self, iterations: int, reason: str) -> dict:
        """What a stopped sweep keeps: every lane's settings and its curve so far."""
        points = []
        for lane in self.here:
            point, curve = self.points[lane], sorted(self.curves[lane])
            points.append({"lane": lane, **point, "reported_iterations": [i for i, _ in curve],
                           "payoffs": [_finite(p) for _, p in curve]})  # fmt: skip
        # In a group of processes this one holds only its own lanes' curves (a stopped process
        # does not wait for the others): say which lanes are elsewhere, in their lane files.
        elsewhere = sorted(set(range(len(self.points))) - set(self.here))
        return {"interrupted": reason, "iterations": iterations, "lanes": self.lanes,
                "total_lanes": len(self.points), "lanes_in_other_processes": elsewhere,
                "points": points}  # fmt: skip


def write_partial_lane_files(partial: dict, out_dir: Path) -> Path:
    """A stopped sweep's `lanes/lane-NNNN.json` for the lanes of this process: each lane's point
    and its curve so far (`reported_iterations`, `payoffs`), marked `"interrupted"`; a sweep run
    again rewrites them whole. Returns the folder."""
    import jax

    folder = out_dir / "lanes"
    folder.mkdir(parents=True, exist_ok=True)
    for point in partial["points"]:
        record = {"lane": point["lane"], "process": jax.process_index(),
                  "interrupted": partial["interrupted"], "iterations": partial["iterations"],
                  **{k: v for k, v in point.items() if k != "lane"}}  # fmt: skip
        write_atomic(folder / f"lane-{point['lane']:04d}.json", json.dumps(record))
    return folder


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def format_partial(partial: dict) -> str:
    """The stopped sweep's lanes: each one's settings and its last reported payoff."""
    lines = [f"stopped by {partial['interrupted']}: the lanes' payoff at their last report"]
    for point in partial["points"]:
        settings = ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in point.items()
            if k not in ("lane", "reported_iterations", "payoffs")
        )
        if point["reported_iterations"]:
            last, payoff = point["reported_iterations"][-1], point["payoffs"][-1]
            shown = "non-finite" if payoff is None else f"{payoff:+.5g}"
            lines.append(f"  {settings}: iteration {last}/{partial['iterations']}, payoff {shown}")
        else:
            lines.append(f"  {settings}: no report yet")
    return "\n".join(lines)
