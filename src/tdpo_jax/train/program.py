"""The pure training programs: K iterations as one `lax.scan`, a whole run for vmapped sweeps."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env

from tdpo_jax import counter
from tdpo_jax.config import HParams, TDPOConfig, validate, validate_config
from tdpo_jax.iteration import (
    IterationMetrics,
    TrainState,
    init_train_state,
    make_iteration,
    steps_per_iteration,
)
from tdpo_jax.train.sinks import ProgressFn, grouped

Chunk = Callable[[TrainState, HParams], tuple[TrainState, IterationMetrics]]
CountedChunk = Callable[[TrainState, HParams, jax.Array], tuple[TrainState, IterationMetrics]]
ReportingChunk = Callable[[TrainState, HParams, Any], tuple[TrainState, IterationMetrics]]


def make_chunk(env: Env, config: TDPOConfig, num_iterations: int) -> Chunk:
    """`chunk(state, hparams) -> (state, metrics over [K])`: K iterations in a `lax.scan`."""
    iteration = make_iteration(env, config)

    def chunk(state: TrainState, hparams: HParams) -> tuple[TrainState, IterationMetrics]:
        return jax.lax.scan(lambda s, _: iteration(s, hparams), state, None, length=num_iterations)

    return chunk


def make_counted_chunk(env: Env, config: TDPOConfig, capacity: int) -> CountedChunk:
    """`chunk(state, hparams, count) -> (state, metrics over [capacity])`: `count` ≤ `capacity`
    iterations, the count an argument (a traced int32), so that one compiled program runs chunks
    of every size up to `capacity`. The metrics of iteration i are row i; the rows from `count`
    on are zeros. The iterations are `make_chunk`'s: the host loop (`fit`) runs this one, so a
    run compiles its chunk once however it is cut (the leg's with the rollout kernel takes ~100 s
    on a GPU)."""
    # jitted so that the metrics' shapes (eval_shape) and the loop's body share one trace
    # (the leg's iteration takes seconds to trace); XLA inlines the nested call
    iteration = jax.jit(make_iteration(env, config))

    def chunk(
        state: TrainState, hparams: HParams, count: jax.Array
    ) -> tuple[TrainState, IterationMetrics]:
        shapes = jax.eval_shape(iteration, state, hparams)[1]
        rows = jax.tree.map(lambda leaf: jnp.zeros((capacity, *leaf.shape), leaf.dtype), shapes)

        def one(i: jax.Array, carry: tuple[TrainState, IterationMetrics]):
            state, rows = carry
            state, metrics = iteration(state, hparams)
            return state, jax.tree.map(lambda row, value: row.at[i].set(value), rows, metrics)

        return jax.lax.fori_loop(0, count, one, (state, rows))

    return chunk


def make_train(
    env: Env,
    config: TDPOConfig,
    num_iterations: int,
    *,
    progress_fn: ProgressFn | None = None,
    progress_every: int = 10,
) -> Callable[[jax.Array, HParams], tuple[TrainState, IterationMetrics]]:
    """Pure `train(key, hparams) -> (final state, metrics over [num_iterations])`.

    The float hyper-parameters are pytree leaves, so

        train = jax.jit(jax.vmap(make_train(env, config, 50), in_axes=(0, 0)))
        state, metrics = train(keys, hparams_batch)   # seeds × settings, one compile

    Changing `config` (shapes, loop lengths) recompiles; changing `hparams` does not. Called with
    concrete `hparams` (not under `jit`), they are validated first.

    Args:
      env, config, num_iterations: what to train, how, for how long (static).
      progress_fn: off by default. If given, a host callback (`jax.debug.callback`) calls
        `progress_fn(env_steps, metrics)` (the grouped metrics of `tdpo_jax.train.sinks`) after
        every `progress_every` iterations while the program runs; under `vmap` it is called
        once per lane. The callback does not change the numbers, only when the host hears them.
        `train`'s optional third argument `report_progress`, vmapped with the lanes, is a
        bool (False silences the lane: the padding copies of a sharded sweep,
        `sharding.run_lanes`) or an integer lane id (< 0 silences the lane; ≥ 0 reports it as
        `metrics["train/lane"]`, so that the host can tell the lanes' reports apart).
      progress_every: iterations between progress calls.
    """
    validate_config(config)
    if num_iterations < 1 or progress_every < 1:
        raise ValueError(
            f"num_iterations={num_iterations} and progress_every={progress_every} must be ≥ 1"
        )
    chunk = _reporting_chunk(env, config, num_iterations, progress_fn, progress_every)

    def train(
        key: jax.Array, hparams: HParams, report_progress: Any = True
    ) -> tuple[TrainState, IterationMetrics]:
        if not any(isinstance(h, jax.core.Tracer) for h in hparams):
            validate(config, hparams)
        hparams = HParams(*(jnp.asarray(h) for h in hparams))
        return chunk(init_train_state(env, config, key, hparams), hparams, report_progress)

    return train


def _reporting_chunk(
    env: Env, config: TDPOConfig, num_iterations: int, progress_fn: ProgressFn | None, every: int
) -> ReportingChunk:
    """`make_chunk` with a host callback every `every` iterations (scan index unbatched, so the
    `cond` stays a branch under vmap instead of a select that would call back every time); with
    no `progress_fn`, `make_chunk` itself (its third argument ignored)."""
    if progress_fn is None:
        plain = make_chunk(env, config, num_iterations)
        return lambda state, hparams, _lane_reports: plain(state, hparams)
    iteration = make_iteration(env, config)
    per_iteration = steps_per_iteration(config, env.action_size)

    def report(metrics: IterationMetrics, lane_reports: np.ndarray) -> None:
        lane = np.asarray(lane_reports)
        if (not lane) if lane.dtype == np.bool_ else lane < 0:
            return
        (row,) = metrics_to_rows(jax.tree.map(lambda x: np.asarray(x)[None], metrics), 0)
        row["iteration"] = int(metrics_iteration(metrics, per_iteration))
        reported = grouped(row, per_iteration)
        if lane.dtype != np.bool_:
            reported["train/lane"] = float(lane)
        progress_fn(row["env_steps"], reported)

    def body(state: TrainState, index: jax.Array, hparams: HParams, lane_reports: Any):
        state, metrics = iteration(state, hparams)
        jax.lax.cond(
            (index + 1) % every == 0,
            lambda m, r: jax.debug.callback(report, m, r),
            lambda m, r: None,
            metrics,
            _lane_flag(lane_reports),
        )
        return state, metrics

    def chunk(state: TrainState, hparams: HParams, lane_reports: Any):
        indices = jnp.arange(num_iterations)
        return jax.lax.scan(lambda s, i: body(s, i, hparams, lane_reports), state, indices)

    return chunk


def _lane_flag(lane_reports: Any) -> jax.Array:
    """A bool stays a bool; an integer lane id stays an int32 (see `make_train`)."""
    value = jnp.asarray(lane_reports)
    return (
        value.astype(jnp.int32) if jnp.issubdtype(value.dtype, jnp.integer) else value.astype(bool)
    )


def metrics_iteration(metrics: IterationMetrics, per_iteration: int) -> int:
    """The iteration number of one iteration's metrics (its env steps / steps per iteration)."""
    return counter.to_int(metrics.env_steps) // max(per_iteration, 1)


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


def check_iteration_steps(env: Env, config: TDPOConfig) -> None:
    """Refuses settings whose one iteration simulates more env steps than the 64-bit step
    counter adds at once (2**32 − 1, `tdpo_jax.counter`): it would fail after the first one.

    Raises:
      ValueError: naming the steps per iteration and the settings that set it.
    """
    per_iteration = steps_per_iteration(config, env.action_size)
    if per_iteration >= 2**32:
        raise ValueError(
            f"num_pairs={config.num_pairs}, horizon={config.horizon} and line_search_states="
            f"{config.line_search_states} make one iteration simulate {per_iteration:.3g} env "
            "steps; valid: fewer than 2**32 per iteration (lower num_pairs or horizon)"
        )


def iterations_for_budget(env: Env, config: TDPOConfig, num_timesteps: int) -> int:
    """Iterations that simulate at least `num_timesteps` env steps (every iteration simulates
    the same number, `steps_per_iteration`), rounded up to a whole iteration."""
    if num_timesteps < 1:
        raise ValueError(f"num_timesteps={num_timesteps} must be ≥ 1")
    return math.ceil(num_timesteps / steps_per_iteration(config, env.action_size))
