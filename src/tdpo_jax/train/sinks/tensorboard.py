"""`--log tensorboard`: scalars against env steps in TensorBoard event files."""

from __future__ import annotations

import math
import secrets
import time
from pathlib import Path

from tdpo_jax.train.sinks.registry import SinkContext, register


class TensorBoardSink:
    """Every metric of an iteration as one TensorBoard event at its env steps, written in the
    caller's thread (tensorboardX's `EventsWriter`: the records a SummaryWriter writes).

    tensorboardX's SummaryWriter writes from a thread of its own; when that thread dies on a
    failed write (a full disk), every later `add_scalar`, flush and its exit handler wait for it
    forever. Written here, a failure is an OSError at the write, which the run's sink guard
    reports before dropping the sink (`guard.GuardedSink`).

    `purge_step` (a resumed run's checkpointed env steps) tells TensorBoard to drop the events
    that an interrupted run wrote past its checkpoint.
    """

    def __init__(self, logdir: str | Path, purge_step: int | None = None) -> None:
        from tensorboardX.event_file_writer import EventsWriter
        from tensorboardX.proto.event_pb2 import Event, SessionLog

        self._event = Event
        Path(logdir).mkdir(parents=True, exist_ok=True)
        # A suffix of its own: two writers opened in the same second never share a file.
        suffix = f".{secrets.token_hex(3)}"
        self.writer = EventsWriter(str(Path(logdir) / "events"), suffix)
        if purge_step is not None:
            start = SessionLog(status=SessionLog.START)
            event = Event(step=purge_step, wall_time=time.time(), session_log=start)
            self.writer.write_event(event)

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        from tensorboardX.proto.summary_pb2 import Summary

        values = [
            Summary.Value(tag=name, simple_value=value)
            for name, value in metrics.items()
            if name != "time/chunk_end" and math.isfinite(value)
        ]
        event = self._event(step=env_steps, wall_time=time.time(), summary=Summary(value=values))
        self.writer.write_event(event)
        if metrics.get("time/chunk_end", 1.0):
            self.writer.flush()

    def close(self) -> None:
        self.writer.close()


@register("tensorboard", "TensorBoard event files in <run_dir>/tensorboard (tensorboardX)")
def open_tensorboard(context: SinkContext) -> TensorBoardSink:
    return TensorBoardSink(context.run_dir / "tensorboard", purge_step=context.purge_step)
