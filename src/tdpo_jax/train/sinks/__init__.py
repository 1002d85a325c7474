"""Training metrics as data: grouped names, the sinks that consume them, and their registry.

`fit(..., progress_fn=fn)` calls `fn(env_steps, metrics)` once per iteration, in order, after
each chunk (Brax's `progress_fn(step, metrics)` convention), with `metrics` a flat dict of floats
under grouped names:

    train/…        payoff, return, advantages, gradient norm, step counts, rejections
    cg/…           CG iterations, residuals, convergence
    line_search/…  α_max, the chosen coefficient, the step scale, W₂, predicted and realised gain
    explore/…      the exploration σ per action dimension (explore/std_0, explore/std_1, …)
    time/…         seconds per iteration, since the start, iterations/s, env steps/s, and
                   time/chunk_end (1 on the last iteration of a chunk, else 0)

The rows that `fit` returns and writes to metrics.jsonl keep the flat names (`normalized_payoff`,
`env_steps`, …) and are written as they are (`JsonlSink`); `grouped` and `flat` map one to the
other (`names`). Each sink is `sink(env_steps, metrics)` plus `close()`:

    console      PrintProgress: the progress line on stdout (always)
    jsonl        JsonlSink: metrics.jsonl (always; the run's own record)
    tensorboard  TensorBoardSink (`--log tensorboard`, the default)
    wandb        WandbSink (`--log wandb`; wandb imported only when made)

The `--log` targets are a registry (`registry`): a new sink is one new module in this package
that registers itself. A run calls each of them through `guard`, so one that fails or stalls is
reported and dropped while training goes on.
"""

from tdpo_jax.train.sinks.console import PrintProgress, progress_line
from tdpo_jax.train.sinks.guard import GuardedSink, SinkSet, fan_out
from tdpo_jax.train.sinks.jsonl import JsonlSink
from tdpo_jax.train.sinks.names import BOOL_KEYS, DERIVED, GROUPED_NAMES, INT_KEYS, flat, grouped
from tdpo_jax.train.sinks.registry import (
    ProgressFn,
    Sink,
    SinkContext,
    check_available,
    check_log_targets,
    parse_log_targets,
    register,
    registered,
)
from tdpo_jax.train.sinks.tensorboard import TensorBoardSink
from tdpo_jax.train.sinks.wandb import WandbSink

__all__ = [
    "BOOL_KEYS",
    "DERIVED",
    "GROUPED_NAMES",
    "INT_KEYS",
    "GuardedSink",
    "JsonlSink",
    "PrintProgress",
    "ProgressFn",
    "Sink",
    "SinkContext",
    "SinkSet",
    "TensorBoardSink",
    "WandbSink",
    "check_available",
    "check_log_targets",
    "fan_out",
    "flat",
    "grouped",
    "open_run_sinks",
    "parse_log_targets",
    "progress_line",
    "register",
    "registered",
]


def open_run_sinks(names, context: SinkContext, timeout_s: float, warn) -> list[GuardedSink]:
    """The named `--log` sinks of one run, each guarded (`GuardedSink`), in the given order."""
    known = registered()
    check_log_targets(names)
    return [
        GuardedSink(name, lambda r=known[name]: r.open(context), timeout_s, warn) for name in names
    ]
