"""metrics.jsonl: the run's own record of every iteration, one flat JSON row per line.

Not an optional sink: resuming cuts it back to a checkpoint and the summary is built from its
rows, so a run whose metrics.jsonl cannot be written stops (its state saved where it can be)
instead of training on without a record.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any


class JsonlSink:
    """Appends flat rows to a JSONL file, one write (and fsync) per call.

    A failed write (a full disk) truncates the file back to its last complete row before the
    error propagates, so the file never ends in half a line. `offset` is the file's size after
    the last complete write (saved with each checkpoint).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.offset = self.path.stat().st_size if self.path.exists() else 0

    def append(self, rows: Iterable[dict[str, Any]]) -> None:
        """Writes `rows` (each as it is, one line) at the end of the file.

        Raises:
          OSError: naming the file and the cause (the file keeps its complete rows).
        """
        data = "".join(json.dumps(row) + "\n" for row in rows)
        if not data:
            return
        try:
            with open(self.path, "a") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        except OSError as error:
            try:
                with open(self.path, "r+") as f:
                    f.truncate(self.offset)
            except OSError:
                pass  # the write's own error is the one to report
            raise OSError(f"cannot append to {self.path}: {error.strerror or error}") from error
        self.offset += len(data.encode())

    def close(self) -> None:
        pass
