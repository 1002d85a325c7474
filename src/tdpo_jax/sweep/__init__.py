"""Seeds × hyper-parameter grids as one vmapped, jitted program.

    from tdpo_jax import envs, sweep
    env = envs.make("pendulum_nlr_v1")
    result = sweep.run_sweep(env, {"cg_damping": [0.1, 2.0]}, seeds=[0, 1], iterations=50)

Only float hyper-parameters (`HParams` fields) can be swept this way: they are pytree leaves.
Static settings (`TDPOConfig`: shapes, loop lengths) are fixed for the whole sweep.

In a group of processes (`tdpo_jax.processes.join` first, the same call on every process) the
lanes are split over every process's devices; every process gets the whole result, and
`process_lanes` in it names the lanes this process computed (the ones `write_lane_files`
writes), so that each process writes its own lanes and one the table.
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env

from tdpo_jax import sharding
from tdpo_jax.config import HParams, for_env
from tdpo_jax.files import write_atomic
from tdpo_jax.train import make_train
from tdpo_jax.train.sinks import ProgressFn


def grid_points(grid: dict[str, list[float]], seeds: list[int]) -> list[dict[str, Any]]:
    """Every (seed, setting) combination, seeds varying fastest.

    Raises:
      ValueError: a grid key is not an HParams field, or a value list is empty.
    """
    unknown = sorted(set(grid) - set(HParams._fields))
    if unknown:
        raise ValueError(
            f"cannot sweep {unknown}: sweepable (float) settings are {', '.join(HParams._fields)}"
        )
    empty = [name for name, values in grid.items() if not values]
    if empty or not seeds:
        raise ValueError(f"empty value list for {empty or 'seeds'}")
    names = list(grid)
    return [
        {"seed": seed, **dict(zip(names, values, strict=True))}
        for values in itertools.product(*grid.values())
        for seed in seeds
    ]


def stack_lanes(points: list[dict[str, Any]], base: HParams) -> tuple[jax.Array, HParams]:
    """PRNG keys [lanes] and HParams columns [lanes] for vmapping `make_train` over `points`.

    Args:
      points: one dict per lane with its "seed" and any HParams fields it sets (other keys are
        ignored).
      base: the value of every field a point does not set.
    """
    dtype = jnp.zeros(()).dtype
    columns = {
        name: jnp.array([p.get(name, getattr(base, name)) for p in points], dtype)
        for name in HParams._fields
    }
    keys = jnp.stack([jax.random.PRNGKey(p["seed"]) for p in points])
    return keys, HParams(**columns)


def run_sweep(
    env: Env,
    grid: dict[str, list[float]],
    seeds: list[int],
    iterations: int,
    *,
    devices: int | None = None,
    progress_fn: ProgressFn | None = None,
    progress_every: int = 10,
    **settings: Any,
) -> dict[str, Any]:
    """Trains every grid point × seed in one jitted vmap and summarises each lane.

    Args:
      env: any Brax env.
      grid: HParams field → values to try (the Cartesian product is taken).
      seeds: PRNG seeds, each run at every grid point.
      iterations: TDPO iterations per lane.
      devices: local devices (of every process) the lanes are split over (None: all;
        `sharding.run_lanes`). Each lane gets the bits it gets on one device of one process.
      progress_fn: if given, called by a host callback every `progress_every` iterations,
        once per lane (`make_train`'s progress_fn; padding copies stay quiet), with the lane's
        index in `points` as `metrics["train/lane"]`; off by default.
      **settings: fixed TDPO settings (TDPOConfig or HParams fields) for all lanes.
    Raises:
      ValueError: a bad grid key or value (naming it), a bad setting, a count < 1, or more
        devices than there are; before anything is compiled.
    Returns:
      {"points": [{seed, setting..., initial/final/best payoff}], "compile_and_run_s", "lanes",
       "payoff_curves": [lanes, iterations] list, "device", "processes", "process_lanes": the
       lanes this process computed}.
    """
    if iterations < 1:
        raise ValueError(f"iterations={iterations} must be ≥ 1")
    config, base = for_env(env, **settings)
    mesh = sharding.lane_mesh(devices)
    points = grid_points(grid, seeds)
    for point in points:  # each grid value, named in the message if it is bad
        values = {k: v for k, v in point.items() if k != "seed"}
        try:
            for_env(env, **settings, **values)
        except ValueError as error:
            raise ValueError(f"--grid {values}: {error}") from None
    keys, hparams = stack_lanes(points, base)
    start = time.perf_counter()
    train = make_train(
        env, config, iterations, progress_fn=progress_fn, progress_every=progress_every
    )
    _, metrics = _run_lanes(train, mesh, keys, hparams)
    payoff = np.asarray(metrics.normalized_payoff)  # [lanes, iterations], on the host
    rejected = np.asarray(metrics.rejected).sum(axis=1)  # [lanes]
    elapsed = time.perf_counter() - start
    for point, curve, n in zip(points, payoff, rejected, strict=True):
        point.update(
            initial_payoff=float(curve[0]),
            final_payoff=float(curve[-1]),
            best_payoff=float(curve.max()),
            rejected_iterations=int(n),
        )
    return {
        "points": points,
        "lanes": len(points),
        "iterations": iterations,
        "compile_and_run_s": elapsed,
        "payoff_curves": payoff.tolist(),
        "device": sharding.describe_devices(mesh.devices.flat),
        "processes": jax.process_count(),
        "process_lanes": sharding.process_lanes(len(points), mesh),
    }


def _run_lanes(train: Any, mesh: Any, keys: jax.Array, hparams: HParams) -> Any:
    """`sharding.run_lanes` of the vmapped `train`, each lane's index (-1 on the padding copies,
    which stay quiet) as its third argument: the progress reports name their lane, so a sweep
    that is stopped keeps every lane's curve so far."""

    def lane(key: jax.Array, hparams: HParams, index: jax.Array, real: jax.Array) -> Any:
        return train(key, hparams, jnp.where(real, index, -1))

    ids = jnp.arange(len(keys))
    return sharding.run_lanes(jax.vmap(lane), mesh, keys, hparams, ids, mark_padding=True)


def lane_record(result: dict[str, Any], lane: int) -> dict[str, Any]:
    """What a lane file holds: the lane's point and summary, its payoff curve, the sweep's size
    and the process that computed it."""
    return {
        "lane": lane,
        "process": jax.process_index(),
        **result["points"][lane],
        "payoff_curve": result["payoff_curves"][lane],
        "lanes": result["lanes"],
        "iterations": result["iterations"],
    }


def write_lane_files(result: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """Writes `out_dir/lanes/lane-NNNN.json` for each lane this process computed (each process of
    a group writes its own lanes only); returns the paths."""
    folder = Path(out_dir) / "lanes"
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for lane in result["process_lanes"]:
        path = folder / f"lane-{lane:04d}.json"
        write_atomic(path, json.dumps(lane_record(result, lane)))
        paths.append(path)
    return paths


def format_table(result: dict[str, Any]) -> str:
    """A plain-text table of the sweep's lanes, best final payoff first."""
    points = sorted(result["points"], key=lambda p: -p["final_payoff"])
    summary = ("initial_payoff", "final_payoff", "best_payoff", "rejected_iterations")
    keys = [k for k in points[0] if k not in summary]
    header = " ".join(f"{k:>20}" for k in keys) + "   initial     final      best  rejected"
    lines = [header]
    for p in points:
        cells = " ".join(f"{p[k]:>20.6g}" for k in keys)
        lines.append(
            f"{cells} {p['initial_payoff']:+9.4f} {p['final_payoff']:+9.4f} "
            f"{p['best_payoff']:+9.4f} {p.get('rejected_iterations', 0):>9d}"
        )
    return "\n".join(lines)
