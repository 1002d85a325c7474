"""One writer per run directory: an OS lock on `<run_dir>/.lock`, held while a process writes it.

The lock is `fcntl.flock` on a file that stays in the directory: the kernel releases it when the
process that holds it ends, however it ends (kill -9 included), so no stale lock ever blocks a
later resume and there is nothing to clean up. The holder writes its pid and start time into the
file, so a second writer (a second `--resume` of the same run, a `--overwrite` of a running run)
is refused with a message that names the process to wait for or stop.

The file is never deleted (a process could otherwise lock a new file of the same name while
another still holds the old one) and `--overwrite` leaves it in place.
"""

from __future__ import annotations

import datetime
import fcntl
import os
from pathlib import Path

LOCK_FILE = ".lock"


class RunDirInUseError(OSError):
    """Another process writes this run directory."""


class RunDirLock:
    """`with RunDirLock(run_dir): ...` holds the directory's lock for the block.

    Raises (on entering):
      RunDirInUseError: another process holds it (the message names its pid when it wrote one).
      PermissionError: the lock file cannot be created (the directory is not writable).
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self.fd: int | None = None

    def acquire(self) -> RunDirLock:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as error:
            raise PermissionError(
                f"cannot lock run directory {str(self.run_dir)!r}: {error.strerror or error}"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            raise RunDirInUseError(
                f"run directory {str(self.run_dir)!r} is being written by another process"
                f"{holder}; wait for it to finish or stop it (one writer per run directory)"
            ) from None
        try:
            stamp = datetime.datetime.now().isoformat(timespec="seconds")
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()} {stamp}\n".encode(), 0)
        except OSError:
            pass  # a full disk: the lock holds all the same, only the message lacks the pid
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor releases the flock
            self.fd = None

    def __enter__(self) -> RunDirLock:
        return self.acquire()

    def __exit__(self, *exc_info: object) -> None:
        self.release()


def _read_holder(fd: int) -> str:
    """' (pid 1234, since 2026-01-01T12:00:00)' from the lock file, or '' if it holds none."""
    try:
        text = os.pread(fd, 200, 0).decode(errors="replace").split()
    except OSError:
        return ""
    if len(text) >= 2 and text[0].isdigit():
        return f" (pid {text[0]}, since {text[1]})"
    return ""
