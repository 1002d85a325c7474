"""Training: pure `make_train` for sweeps, and `fit`, the chunked host loop behind the CLI.

`make_train(env, config, num_iterations)` returns a pure `train(key, hparams)`; vmap it over keys
and hyper-parameters for a sweep in one compile. `fit(env, config, hparams, key, num_iterations)`
runs the same iteration in jitted chunks and reports, saves and checks only between chunks.

    python -m tdpo_jax.train --env pendulum_nlr_v1 --iterations 200
"""

from tdpo_jax.train.loop import NonFiniteError, fit
from tdpo_jax.train.program import (
    Chunk,
    CountedChunk,
    iterations_for_budget,
    make_chunk,
    make_counted_chunk,
    make_train,
    metrics_to_rows,
)
from tdpo_jax.train.runner import ChunkRunner, ChunkSizer, TrainingInterrupted

__all__ = [
    "Chunk",
    "ChunkRunner",
    "ChunkSizer",
    "CountedChunk",
    "NonFiniteError",
    "TrainingInterrupted",
    "fit",
    "iterations_for_budget",
    "make_chunk",
    "make_counted_chunk",
    "make_train",
    "metrics_to_rows",
]
