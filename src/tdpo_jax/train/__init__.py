"""Training: pure `make_train` for sweeps, and the chunked host loop behind the CLI.

`make_train(env, config, num_iterations)` returns a pure `train(key, hparams)`; vmap it over keys
and hyper-parameters for a sweep in one compile. `fit` runs the same iteration in jitted chunks of
K iterations and only logs, prints and saves between chunks.

    python -m tdpo_jax.train --env pendulum_nlr_v1 --iterations 200
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env

from tdpo_jax import counter
from tdpo_jax.config import HParams, TDPOConfig
from tdpo_jax.iteration import IterationMetrics, TrainState, init_train_state, make_iteration

Chunk = Callable[[TrainState, HParams], tuple[TrainState, IterationMetrics]]


def make_chunk(env: Env, config: TDPOConfig, num_iterations: int) -> Chunk:
    """`chunk(state, hparams) -> (state, metrics over [K])`: K iterations in a `lax.scan`."""
    iteration = make_iteration(env, config)

    def chunk(state: TrainState, hparams: HParams) -> tuple[TrainState, IterationMetrics]:
        return jax.lax.scan(lambda s, _: iteration(s, hparams), state, None, length=num_iterations)

    return chunk


def make_train(
    env: Env, config: TDPOConfig, num_iterations: int
) -> Callable[[jax.Array, HParams], tuple[TrainState, IterationMetrics]]:
    """Pure `train(key, hparams) -> (final state, metrics over [num_iterations])`.

    The float hyper-parameters are pytree leaves, so

        train = jax.jit(jax.vmap(make_train(env, config, 50), in_axes=(0, 0)))
        state, metrics = train(keys, hparams_batch)   # seeds × settings, one compile

    Changing `config` (shapes, loop lengths) recompiles; changing `hparams` does not.
    """
    chunk = make_chunk(env, config, num_iterations)

    def train(key: jax.Array, hparams: HParams) -> tuple[TrainState, IterationMetrics]:
        hparams = HParams(*(jnp.asarray(h) for h in hparams))
        return chunk(init_train_state(env, config, key, hparams), hparams)

    return train


def metrics_to_rows(metrics: IterationMetrics, first_iteration: int) -> list[dict[str, Any]]:
    """Host-side rows (one per iteration) of a chunk's stacked metrics, JSON-ready."""
    host = jax.device_get(metrics._replace(env_steps=None, counted_steps=None))
    env_steps = np.atleast_1d(counter.to_int(metrics.env_steps))
    counted = np.atleast_1d(counter.to_int(metrics.counted_steps))
    rows = []
    for i in range(len(env_steps)):
        row: dict[str, Any] = {"iteration": first_iteration + i + 1}
        for name, values in host._asdict().items():
            if values is None:
                continue
            value = np.asarray(values[i])
            row[name] = value.tolist() if value.ndim else value.item()
        row["env_steps"], row["counted_steps"] = int(env_steps[i]), int(counted[i])
        rows.append(row)
    return rows


def progress_line(row: dict[str, Any], iterations_per_s: float, steps_per_s: float) -> str:
    """One human-readable line per chunk."""
    std = ",".join(f"{s:.3g}" for s in row["exploration_std"])
    return (
        f"it {row['iteration']:6d} | env_steps {row['env_steps']:.4g} | "
        f"payoff {row['normalized_payoff']:+.5g} | return {row['undiscounted_return']:+.5g} | "
        f"σ [{std}] | cg r² {row['cg_residual_sq_final']:.2e} | "
        f"ls c {row['line_search_coef']:.3g} | step {row['step_scale']:.3g} | "
        f"{iterations_per_s:.2f} it/s | {steps_per_s:.3g} steps/s"
    )


def fit(
    env: Env,
    config: TDPOConfig,
    hparams: HParams,
    key: jax.Array,
    num_iterations: int,
    chunk_size: int = 10,
    metrics_path: Path | None = None,
    log: Callable[[str], None] = print,
    state: TrainState | None = None,
) -> tuple[TrainState, list[dict[str, Any]]]:
    """Trains for `num_iterations` in jitted chunks, appending each iteration's row to a JSONL file.

    On an exception or Ctrl-C the rows written so far stay on disk; the state reached is attached
    to the exception as `exc.train_state` so the caller can save it.

    Returns:
      (final TrainState, all rows).
    """
    if num_iterations < 1 or chunk_size < 1:
        raise ValueError(f"num_iterations={num_iterations} and chunk_size={chunk_size} must be ≥ 1")
    hparams = HParams(*(jnp.asarray(h, jnp.zeros(()).dtype) for h in hparams))
    state = init_train_state(env, config, key, hparams) if state is None else state
    chunk_size = min(chunk_size, num_iterations)
    compiled: dict[int, Any] = {}
    rows: list[dict[str, Any]] = []
    done = 0
    try:
        while done < num_iterations:
            size = min(chunk_size, num_iterations - done)
            if size not in compiled:
                start = time.perf_counter()
                fn = jax.jit(make_chunk(env, config, size))
                compiled[size] = fn.lower(state, hparams).compile()
                log(
                    f"compiled a chunk of {size} iteration(s) "
                    f"in {time.perf_counter() - start:.1f} s"
                )
            steps_before = counter.to_int(state.env_steps)
            start = time.perf_counter()
            state, metrics = compiled[size](state, hparams)
            jax.block_until_ready(state)
            elapsed = time.perf_counter() - start
            first = int(state.iteration) - size
            chunk_rows = metrics_to_rows(metrics, first)
            steps = chunk_rows[-1]["env_steps"] - steps_before
            for row in chunk_rows:
                row["wall_time_s"] = elapsed / size
            rows.extend(chunk_rows)
            if metrics_path is not None:
                with open(metrics_path, "a") as f:
                    f.writelines(json.dumps(row) + "\n" for row in chunk_rows)
            log(progress_line(chunk_rows[-1], size / elapsed, steps / elapsed))
            done += size
    except BaseException as exc:
        exc.train_state = state  # type: ignore[attr-defined]
        raise
    return state, rows
