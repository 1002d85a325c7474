"""Stop requests from SIGINT (Ctrl-C) and SIGTERM, as a flag that the training loop polls.

A signal handler only records the request; `fit` sees it within a fraction of a second (it polls
while the device works), saves the last completed state and raises `TrainingInterrupted`. A
second signal of the same kind interrupts at once (KeyboardInterrupt / SystemExit), for a run
that is stuck somewhere that does not poll.
"""

from __future__ import annotations

import signal
import sys
import threading
from types import FrameType
from typing import Any

_SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM}
# What a process stopped by a signal conventionally exits with (128 + the signal's number).
EXIT_STATUS = {"SIGINT": 128 + signal.SIGINT, "SIGTERM": 128 + signal.SIGTERM}


class StopOnSignals:
    """`with StopOnSignals() as stop: ... stop.reason()` → None, or "SIGINT" / "SIGTERM".

    Outside the main thread (where Python cannot install handlers) it never reports a stop.
    """

    def __init__(self) -> None:
        self.requested: str | None = None
        self._previous: dict[int, Any] = {}

    def reason(self) -> str | None:
        return self.requested

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        if self.requested == name:  # asked twice: stop now
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            sys.exit(EXIT_STATUS[name])
        self.requested = name
        print(f"{name}: stopping; the last completed iteration is kept", file=sys.stderr)

    def __enter__(self) -> StopOnSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in _SIGNALS.values():
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info: Any) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}
