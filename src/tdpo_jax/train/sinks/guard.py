"""Sinks that can never hold training up: a failing or stalled sink is reported and dropped.

A run's extra sinks (TensorBoard, W&B) each get a thread of their own and a queue: training only
puts rows on the queue, never waits on a write. A sink whose call raises (a full disk, a
read-only directory, a network error) or has not returned for `timeout_s` seconds (a stalled
disk or server) is dropped with one warning line and the run goes on; metrics.jsonl, which the
run writes itself, still holds every row. The console line is called in place (`SinkSet`), and
dropped the same way if it raises (stdout closed).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from tdpo_jax.train.sinks.registry import ProgressFn, Sink

QUEUE_ROWS = 100_000  # rows a sink may fall behind before it is dropped
_CLOSE = object()


def describe(error: BaseException) -> str:
    """One line naming an exception: an OSError's strerror and file where it has them, else its
    message (with its type, for other exceptions)."""
    if isinstance(error, OSError) and error.strerror:
        where = f": {error.filename}" if error.filename else ""
        return f"{error.strerror}{where}"
    text = (str(error).strip().splitlines() or [""])[0][:300]
    if isinstance(error, OSError | ValueError) and text:
        return text
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


class GuardedSink:
    """One sink, opened and called in a daemon thread of its own (see the module docstring).

    Args:
      name: how warnings name it (the `--log` target).
      open_sink: makes the sink (in the thread: opening may block, e.g. W&B's login).
      timeout_s: a call (or the opening) that has not returned after this long drops the sink.
      warn: where the one warning line goes.
    """

    def __init__(
        self,
        name: str,
        open_sink: Callable[[], Sink],
        timeout_s: float,
        warn: Callable[[str], None],
    ) -> None:
        self.name, self.timeout_s, self.warn = name, timeout_s, warn
        self.queue: queue.Queue = queue.Queue(maxsize=QUEUE_ROWS)
        self.error: str | None = None
        self.busy_since: float | None = time.monotonic()  # the opening counts as a call
        self.dropped = False
        self.thread = threading.Thread(
            target=self._work, args=(open_sink,), name=f"sink-{name}", daemon=True
        )
        self.thread.start()

    def _work(self, open_sink: Callable[[], Sink]) -> None:
        try:
            sink = open_sink()
            self.busy_since = None
            while (item := self.queue.get()) is not _CLOSE:
                self.busy_since = time.monotonic()
                sink(*item)
                self.busy_since = None
            self.busy_since = time.monotonic()
            sink.close()
            self.busy_since = None
        except BaseException as error:  # reported by the training thread (`_check`)
            self.error = describe(error)
            self.busy_since = None

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        if self._check():
            return
        try:
            self.queue.put_nowait((env_steps, metrics))
        except queue.Full:
            self._drop(f"it fell {QUEUE_ROWS} rows behind")

    def _check(self) -> bool:
        """Drops the sink if it failed or stalls; True when it is dropped."""
        if self.dropped:
            return True
        if self.error is not None:
            self._drop(f"it failed: {self.error}")
        elif self.busy_since is not None and time.monotonic() - self.busy_since > self.timeout_s:
            self._drop(f"it has not returned for {self.timeout_s:g} s")
        return self.dropped

    def _drop(self, why: str) -> None:
        self.dropped = True
        self.warn(
            f"warning: the {self.name} sink is dropped ({why}); training goes on and "
            "metrics.jsonl keeps every row"
        )

    def close(self) -> None:
        """Lets the sink write what is queued and close, waiting at most `timeout_s` for it."""
        if self._check():
            return
        try:
            self.queue.put(_CLOSE, timeout=self.timeout_s)
        except queue.Full:
            self._drop(f"it fell {QUEUE_ROWS} rows behind")
            return
        self.thread.join(self.timeout_s)
        if self.thread.is_alive():
            self._drop(f"it did not finish writing within {self.timeout_s:g} s")
        else:
            self._check()


class SinkSet:
    """One progress_fn over several sinks, called in turn; a sink that raises is reported and
    dropped (GuardedSinks report their own failures)."""

    def __init__(self, sinks: Sequence[Any], warn: Callable[[str], None]) -> None:
        self.sinks, self.warn = list(sinks), warn

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        for sink in list(self.sinks):
            try:
                sink(env_steps, metrics)
            except Exception as error:
                self.sinks.remove(sink)
                self.warn(
                    f"warning: the {type(sink).__name__} sink is dropped (it failed: "
                    f"{describe(error)}); training goes on"
                )

    def close(self) -> None:
        for sink in self.sinks:
            try:
                sink.close()
            except Exception as error:
                self.warn(f"warning: closing {type(sink).__name__} failed: {describe(error)}")


def fan_out(sinks: Sequence[ProgressFn]) -> ProgressFn:
    """One progress_fn that calls every sink in turn (errors propagate: for the API, where the
    caller's own sinks should fail loudly)."""

    def progress_fn(env_steps: int, metrics: dict[str, float]) -> None:
        for sink in sinks:
            sink(env_steps, metrics)

    return progress_fn
