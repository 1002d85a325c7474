"""Running jitted chunks without blocking the host: compile in a thread, dispatch asynchronously,
poll for readiness, so a stop request (Ctrl-C, SIGTERM) is served within a fraction of a second
even while a chunk of leg iterations runs for minutes, and a heartbeat line says the run is alive.

Chunk sizes: a fixed size if the caller gives one; otherwise one iteration first (the first
progress line comes one iteration after the compile), then the power of two whose run takes about
`target_s` at the first chunk's rate, and what is left over runs on sizes already compiled: two
compiles at most.
On CPU a run's numbers do not depend on how it is cut into chunks (tests/runs/test_runs.py checks it
bit for bit), so a resumed run that is cut differently still matches an uninterrupted one.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

import jax
from brax.envs.base import Env

from tdpo_jax.config import HParams, TDPOConfig
from tdpo_jax.iteration import IterationMetrics, TrainState
from tdpo_jax.rundir.signals import StopRequested
from tdpo_jax.train.options import DEFAULTS
from tdpo_jax.train.program import make_chunk

POLL_S = 0.05  # how often a wait looks at the stop flag and the device


class TrainingInterrupted(StopRequested):
    """A stop request (a signal) ended training; `train_state` is the last completed state."""


class ChunkRunner:
    """Compiles and runs `make_chunk(env, config, size)` for the sizes asked, one compile each.

    Args:
      should_stop: polled while waiting; returns a reason (str) to stop, or None/False.
      log: progress messages (compile times, heartbeats).
      heartbeat_s: seconds between "still running" lines while one chunk runs.
    """

    def __init__(
        self,
        env: Env,
        config: TDPOConfig,
        should_stop: Callable[[], Any] | None = None,
        log: Callable[[str], None] = print,
        heartbeat_s: float = DEFAULTS.heartbeat_s,
    ) -> None:
        self.env, self.config = env, config
        self.should_stop = should_stop or (lambda: None)
        self.log, self.heartbeat_s = log, heartbeat_s
        self.compiled: dict[int, Any] = {}

    def run(
        self, size: int, state: TrainState, hparams: HParams
    ) -> tuple[TrainState, IterationMetrics, float]:
        """(state after `size` iterations, their metrics, seconds they ran, compile excluded)."""
        fn = self._compiled(size, state, hparams)
        reason = self.should_stop()
        if reason:  # asked between chunks: the chunk is not started (a fast one would never wait)
            raise TrainingInterrupted(str(reason))
        start = time.perf_counter()
        new_state, metrics = fn(state, hparams)  # returns at once; the device works on
        first = int(state.iteration) + 1
        self._wait(
            lambda: all(x.is_ready() for x in jax.tree.leaves((new_state, metrics))),
            f"iteration{'s' if size > 1 else ''} {first}"
            + (f"-{first + size - 1}" if size > 1 else ""),
        )
        return new_state, metrics, time.perf_counter() - start

    def _compiled(self, size: int, state: TrainState, hparams: HParams) -> Any:
        if size in self.compiled:
            return self.compiled[size]
        # jax's context-manager settings (`jax.enable_x64(True)`, a matmul precision) are
        # thread-local: the compile thread below must trace under the caller's, not the defaults,
        # and an executable compiled under other settings is another one.
        x64 = bool(jax.config.jax_enable_x64)
        precision = jax.config.jax_default_matmul_precision
        key = (id(self.env), self.config, size, _signature((state, hparams)), x64, precision)
        if key in _EXECUTABLES:  # compiled by an earlier fit on the same env object
            self.compiled[size] = _EXECUTABLES[key][1]
            return self.compiled[size]
        start = time.perf_counter()
        result: dict[str, Any] = {}

        def compile_chunk() -> None:
            try:
                with jax.enable_x64(x64), jax.default_matmul_precision(precision):
                    lowered = jax.jit(make_chunk(self.env, self.config, size)).lower(state, hparams)
                    result["fn"] = lowered.compile()
            except BaseException as error:  # handed to the main thread below
                result["error"] = error

        # A daemon thread: a stop request during a long compile (31 s for the leg) need not
        # wait for it, and exiting the process does not either.
        thread = threading.Thread(target=compile_chunk, daemon=True)
        thread.start()
        self._wait(lambda: not thread.is_alive(), f"compiling a chunk of {size}")
        if "error" in result:
            raise result["error"]
        self.log(f"compiled a chunk of {size} iteration(s) in {time.perf_counter() - start:.1f} s")
        self.compiled[size] = result["fn"]
        _EXECUTABLES[key] = (self.env, result["fn"])  # the env held: its id stays unique
        while len(_EXECUTABLES) > _MAX_EXECUTABLES:
            _EXECUTABLES.popitem(last=False)
        return result["fn"]

    def _wait(self, done: Callable[[], bool], what: str) -> None:
        """Polls `done` until it holds; raises TrainingInterrupted on a stop request."""
        start = last_beat = time.perf_counter()
        while not done():
            reason = self.should_stop()
            if reason:
                raise TrainingInterrupted(str(reason))
            time.sleep(POLL_S)
            now = time.perf_counter()
            if now - last_beat >= self.heartbeat_s:
                self.log(f"  … {what}: running for {now - start:.0f} s")
                last_beat = now


# Compiled chunks by (env id, config, size, argument shapes): a later `fit` on the same env
# object (a notebook, a resumed run in the same process) does not compile again. Each entry holds
# its env, so the id is never reused while the entry lives.
_EXECUTABLES: collections.OrderedDict = collections.OrderedDict()
_MAX_EXECUTABLES = 16


def _signature(tree: Any) -> tuple:
    leaves, treedef = jax.tree.flatten(tree)
    return (treedef, tuple((x.shape, str(x.dtype)) for x in leaves))


class ChunkSizer:
    """The size of the next chunk (see the module docstring).

    Its values come checked from `RunOptions` (chunk_size, chunk_seconds).

    Args:
      fixed: every chunk this size, the last one what remains (None: sized by wall time).
      target_s: wall seconds a chunk should take when sized by wall time.
      max_size: largest chunk when sized by wall time.
      align: chunks end on multiples of this iteration count (checkpoints every N iterations).
    """

    def __init__(
        self,
        fixed: int | None = None,
        target_s: float = DEFAULTS.chunk_seconds,
        max_size: int = 1024,
        align: int | None = None,
    ) -> None:
        self.fixed, self.target_s, self.max_size, self.align = fixed, target_s, max_size, align
        self.target: int | None = None

    def next(
        self,
        remaining: int,
        iteration: int,
        seconds_per_iteration: float | None,
        compiled: Iterable[int] = (),
    ) -> int:
        """Iterations of the next chunk, `remaining` ≥ 1 still to run from `iteration`."""
        limit = remaining
        if self.align:
            limit = min(limit, self.align - iteration % self.align)
        if self.fixed is not None:
            return min(self.fixed, limit)
        if seconds_per_iteration is None:
            return 1
        if self.target is None:  # chosen once, from the first chunk's rate: one more compile
            fit = min(self.max_size, self.align or self.max_size)
            fit = min(fit, max(1.0, self.target_s / seconds_per_iteration))
            self.target = 1 << (int(fit).bit_length() - 1)  # the power of two at or below
        if self.target <= limit:
            return self.target
        # What is left before the end (or a checkpoint) runs on sizes compiled already.
        return max([size for size in compiled if size <= limit], default=1)
