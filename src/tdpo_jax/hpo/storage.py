"""Where a study lives, and how the workers that share it notice one that died.

Any Optuna storage holds a study: an RDB URL (`sqlite:///hpo.db`, `postgresql://user@host/db`,
any SQLAlchemy URL) or a journal file (`journal:PATH`, or a PATH ending in `.log`/`.journal`:
`optuna.storages.JournalStorage` over a `JournalFileBackend`, the storage Optuna recommends for a
shared file system such as NFS). Several worker commands on several machines may work on one
study at once: the storage hands out trial numbers atomically, and the sampler sees the other
workers' running trials (TPE's constant liar).

A worker that dies leaves its trials RUNNING. Optuna's own heartbeat exists for `RDBStorage` and
`study.optimize` only, so the workers here record the same thing on any storage, as a trial
attribute: every `interval` seconds while a batch trains, each of its trials gets
`last_heartbeat` (Unix time). A RUNNING trial whose last heartbeat (or start, before the first)
is older than `stale_after_s` is cut off: `requeue_stale` fails it and enqueues its parameters
again, once, whichever worker sees it first (the storage refuses the second "fail").
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path

import optuna

HEARTBEAT_ATTR = "last_heartbeat"
JOURNAL_PREFIX = "journal:"
JOURNAL_SUFFIXES = (".log", ".journal")


def is_journal(url: str) -> bool:
    """Whether `url` names a journal file rather than an RDB URL."""
    return url.startswith(JOURNAL_PREFIX) or ("://" not in url and url.endswith(JOURNAL_SUFFIXES))


def open_storage(url: str | None) -> optuna.storages.BaseStorage | None:
    """The Optuna storage `url` names (None: None, i.e. in memory), opened once to fail early.

    Raises:
      ValueError: neither an RDB URL nor a journal file, or it cannot be opened (the reason
        in one line: a missing driver, an unreachable server, an unwritable file, …).
    """
    if url is None:
        return None
    try:
        if is_journal(url):
            path = Path(url.removeprefix(JOURNAL_PREFIX)).expanduser()
            if path.is_dir():
                raise IsADirectoryError(f"{str(path)!r} is a directory")
            path.parent.mkdir(parents=True, exist_ok=True)
            backend = optuna.storages.journal.JournalFileBackend(str(path))
            return optuna.storages.JournalStorage(backend)
        if "://" not in url:
            raise ValueError(
                f"--storage {url!r} is not a database URL; for SQLite: "
                f"sqlite:///{url}, or a journal file: {JOURNAL_PREFIX}{url}"
            )
        engine = {}
        if url.startswith(("postgresql", "mysql")):  # an unreachable server: fail in seconds
            engine = {"connect_args": {"connect_timeout": 10}}
        if url.startswith("sqlite:///") and url != "sqlite:///:memory:":
            Path(url.removeprefix("sqlite:///")).expanduser().parent.mkdir(
                parents=True, exist_ok=True
            )
        return optuna.storages.RDBStorage(url, engine_kwargs=engine)
    except ValueError as error:
        if str(error).startswith("--storage"):
            raise
        raise ValueError(f"--storage {url!r} cannot be opened: {_first_line(error)}") from None
    except Exception as error:  # noqa: BLE001 - SQLAlchemy, drivers and the OS raise their own
        raise ValueError(f"--storage {url!r} cannot be opened: {_first_line(error)}") from None


def describe(storage: str | optuna.storages.BaseStorage | None) -> str:
    """The storage as a user named it: its URL, the journal file, or 'memory'."""
    if storage is None:
        return "memory (not resumable)"
    if isinstance(storage, str):
        return storage
    if isinstance(storage, optuna.storages.JournalStorage):  # the path is the backend's own
        path = getattr(getattr(storage, "_backend", None), "_file_path", None)
        return f"{JOURNAL_PREFIX}{path}" if path else "a journal storage"
    return getattr(storage, "url", type(storage).__name__)


def _first_line(error: BaseException) -> str:
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {lines[0]}" if lines else type(error).__name__


def last_sign_of_life(trial: optuna.trial.FrozenTrial) -> float:
    """Unix time of the trial's last heartbeat, or of its start before the first one."""
    beat = trial.user_attrs.get(HEARTBEAT_ATTR)
    if beat is not None:
        return float(beat)
    start = trial.datetime_start
    return start.timestamp() if start is not None else 0.0


def running_trials(
    study: optuna.Study, stale_after_s: float, now: float | None = None
) -> tuple[list[optuna.trial.FrozenTrial], list[optuna.trial.FrozenTrial]]:
    """The study's RUNNING trials split into (alive, stale): stale ones gave no sign of life for
    more than `stale_after_s` seconds."""
    now = time.time() if now is None else now
    alive, stale = [], []
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        (stale if now - last_sign_of_life(trial) > stale_after_s else alive).append(trial)
    return alive, stale


def requeue(study: optuna.Study, trials: Sequence[optuna.trial.FrozenTrial]) -> list[int]:
    """Fails each trial (without a "failure" reason, so it does not count as finished) and
    enqueues its parameters again; a trial another worker failed or finished first is skipped.
    Returns the numbers of the trials this call re-queued."""
    done = []
    for trial in trials:
        try:
            study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
        except (ValueError, RuntimeError, optuna.exceptions.UpdateFinishedTrialError):
            continue  # finished meanwhile, or failed by another worker that re-queues it
        if trial.params:
            study.enqueue_trial(trial.params, user_attrs={"requeued_from": trial.number})
        done.append(trial.number)
    return done


def requeue_stale(study: optuna.Study, stale_after_s: float) -> list[int]:
    """Re-queues the RUNNING trials that gave no sign of life for `stale_after_s` seconds."""
    return requeue(study, running_trials(study, stale_after_s)[1])


class Heartbeat:
    """Records `last_heartbeat` on `trials` now and every `interval_s` seconds until closed.

    Use it around the training of a batch (`with Heartbeat(trials, 30): ...`). A trial another
    worker failed meanwhile (this worker was taken for dead) is no longer beaten for; its
    number is in `lost`.
    """

    def __init__(self, trials: Sequence[optuna.Trial], interval_s: float) -> None:
        self.trials = list(trials)
        self.interval_s = interval_s
        self.lost: set[int] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hpo-heartbeat", daemon=True)

    def beat(self) -> None:
        now = time.time()
        for trial in self.trials:
            if trial.number in self.lost:
                continue
            try:
                trial.set_user_attr(HEARTBEAT_ATTR, now)
            except (optuna.exceptions.UpdateFinishedTrialError, RuntimeError):
                self.lost.add(trial.number)  # another worker failed it: this one was given up
            except Exception:  # noqa: BLE001, S110 - a busy storage: the next beat tries again
                pass

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            self.beat()

    def __enter__(self) -> Heartbeat:
        self.beat()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
