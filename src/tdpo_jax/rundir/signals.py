"""Stop requests from SIGINT (Ctrl-C) and SIGTERM, as a flag that the work in progress polls.

A signal handler only records the request; `fit` sees it within a fraction of a second (it polls
while the device works), saves the last completed state and raises `TrainingInterrupted`. A
second signal while that state is being saved does not cut the save short: it is answered with a
line saying the save goes on. Only a third abandons the save and exits at once (for a save that
hangs on a dead disk; kill -9 does the same).

`run_stoppable` gives the same to work that cannot poll (a sweep's or an HPO batch's single
compiled program, a baseline library's training loop): the work runs in a thread, the main thread
serves the signals, saves what there is and raises `StopRequested` at once.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any, TypeVar

_SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM}
# What a process stopped by a signal conventionally exits with (128 + the signal's number).
EXIT_STATUS = {"SIGINT": 128 + signal.SIGINT, "SIGTERM": 128 + signal.SIGTERM}
POLL_S = 0.05

T = TypeVar("T")


class StopRequested(KeyboardInterrupt):
    """A stop request (a signal) ended the work; `reason` is the signal's name."""

    def __init__(self, reason: str = "SIGINT") -> None:
        super().__init__(reason)
        self.reason = reason

    @property
    def exit_status(self) -> int:
        return EXIT_STATUS.get(self.reason, 130)


class StopOnSignals:
    """`with StopOnSignals() as stop: ... stop.reason()` → None, or "SIGINT" / "SIGTERM".

    Outside the main thread (where Python cannot install handlers) it never reports a stop.
    """

    def __init__(self, what: str = "the last completed iteration is kept") -> None:
        self.what = what
        self.requested: str | None = None
        self.count = 0
        self._previous: dict[int, Any] = {}

    def reason(self) -> str | None:
        return self.requested

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        self.count += 1
        if self.count == 1:
            _STOPPING[0] = True
            self.requested = name
            _say(f"{name}: stopping; {self.what}")
        elif self.count == 2:
            _say(f"{name}: still saving; wait a few seconds (a third signal abandons the save)")
        else:
            _say(f"{name}: abandoning the save")
            os._exit(EXIT_STATUS[self.requested or name])

    def __enter__(self) -> StopOnSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in _SIGNALS.values():
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info: Any) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}


_STOPPING = [False]  # a stop request is being served in this process (see command_handlers)


def command_handlers() -> Any:
    """Installs a command's own SIGINT / SIGTERM handlers (in the main thread) and returns the
    previous ones: until a stop is served, SIGINT raises KeyboardInterrupt and SIGTERM exits 143
    as by default; once one is (`StopOnSignals`), further signals only say that the stop is under
    way, so a late second Ctrl-C, after the save, cannot break the exit with a traceback."""
    _STOPPING[0] = False
    if threading.current_thread() is not threading.main_thread():
        return {}

    def handle(signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        if _STOPPING[0]:
            _say(f"{name}: already stopping")
            return
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(EXIT_STATUS[name])

    return {signum: signal.signal(signum, handle) for signum in _SIGNALS.values()}


def restore_handlers(previous: dict[int, Any]) -> None:
    for signum, handler in previous.items():
        signal.signal(signum, handler)


def _say(line: str) -> None:
    with contextlib.suppress(OSError):  # stderr gone: the stop is served all the same
        print(line, file=sys.stderr, flush=True)


def run_stoppable(
    work: Callable[[], T],
    on_stop: Callable[[str], None],
    what: str = "saving what is done so far",
) -> T:
    """`work()` in a daemon thread while the main thread serves SIGINT/SIGTERM.

    Returns work's result or raises its exception. On a stop request, calls `on_stop(reason)` in
    the main thread (to save what there is; a second signal meanwhile does not cut it short) and
    raises `StopRequested` without waiting for `work`, which may be inside a compiled program
    that cannot be interrupted: the caller should exit the process at once (`os._exit`).
    """
    outcome: dict[str, Any] = {}

    def target() -> None:
        try:
            outcome["value"] = work()
        except BaseException as error:  # handed to the main thread
            outcome["error"] = error

    thread = threading.Thread(target=target, name="stoppable-work", daemon=True)
    with StopOnSignals(what) as stop:
        thread.start()
        while thread.is_alive():
            thread.join(POLL_S)
            reason = stop.reason()
            if reason:
                on_stop(reason)
                raise StopRequested(reason)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]
