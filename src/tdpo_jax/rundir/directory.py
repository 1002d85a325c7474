"""Run directories: unique names, never overwritten by accident, written atomically, resumable.

A new run refuses an existing non-empty directory unless told to `overwrite` it (then only the
files a run writes are removed, and only from a directory that holds a run). Outputs are written
to a temporary file and renamed, so a crash never leaves half a config.json or policy.npz.
"""

from __future__ import annotations

import datetime
import json
import secrets
import shutil
from pathlib import Path
from typing import Any

from tdpo_jax.fields import check_seed, check_value
from tdpo_jax.files import write_atomic
from tdpo_jax.rundir.lock import LOCK_FILE

# What a run writes (tdpo_jax.train.run); `overwrite` removes only these.
RUN_FILES = (
    "config.json",
    "metrics.jsonl",
    "policy.npz",
    "policy_interrupted.npz",
    "summary.json",
    "learning_curve.png",
    "checkpoint",
    "tensorboard",
    "wandb",
)


def default_run_dir(env_name: str, seed: int, root: str | Path = "runs") -> Path:
    """A new, empty runs/<env>-seed<seed>-<date>-<time>-<random> (created here, so two runs
    started in the same second never share one)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    for _ in range(100):
        path = Path(root) / f"{env_name}-seed{seed}-{stamp}-{secrets.token_hex(3)}"
        try:
            path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"could not create a new run directory under {root}")


def check_new_run_dir(run_dir: str | Path, overwrite: bool = False) -> list[str]:
    """The entries of `run_dir` that a new run there would remove (none, or with `overwrite` a
    previous run's files); changes nothing.

    Raises:
      FileExistsError: it exists and is not empty (without overwrite), or holds other files.
      NotADirectoryError: it (or a parent) is a file.
    """
    run_dir = Path(run_dir)
    in_the_way = [p for p in (run_dir, *run_dir.parents) if p.exists() and not p.is_dir()]
    if in_the_way:
        where = "" if in_the_way[0] == run_dir else f" ({str(in_the_way[0])!r})"
        raise NotADirectoryError(
            f"run directory {str(run_dir)!r}{where} is a file, not a directory"
        )
    names = [p.name for p in run_dir.iterdir()] if run_dir.is_dir() else []
    entries = sorted(name for name in names if name != LOCK_FILE)
    if entries and not overwrite:
        raise FileExistsError(
            f"run directory {str(run_dir)!r} is not empty ({', '.join(entries[:5])}"
            f"{', …' if len(entries) > 5 else ''}): pass --resume {run_dir} to continue that run, "
            "--overwrite to replace it, or another --run-dir"
        )
    foreign = [name for name in entries if name not in RUN_FILES]
    if foreign:
        raise FileExistsError(
            f"--overwrite replaces only a run's own files, but {str(run_dir)!r} also holds "
            f"{foreign[:5]}: choose another --run-dir"
        )
    return entries


def prepare_new_run_dir(run_dir: str | Path, overwrite: bool = False) -> Path:
    """Creates `run_dir` for a new run, or empties it of a previous run's files if `overwrite`
    (`check_new_run_dir`; its lock file stays: `tdpo_jax.rundir.lock`).

    Raises:
      FileExistsError: it exists and is not empty (without overwrite), or holds other files.
      NotADirectoryError: it is a file.
      PermissionError: it cannot be written.
    """
    run_dir = Path(run_dir)
    entries = check_new_run_dir(run_dir, overwrite)
    for name in entries:
        path = run_dir / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    run_dir.mkdir(parents=True, exist_ok=True)
    check_writable_dir(run_dir)
    return run_dir


def check_writable_dir(directory: str | Path) -> None:
    """Raises PermissionError unless a file can be created in `directory`."""
    probe = Path(directory) / f".write-test-{secrets.token_hex(4)}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as error:
        raise PermissionError(
            f"cannot write in {str(directory)!r}: {error.strerror or error}"
        ) from None


def check_output_file(path: str | Path, flag: str) -> Path:
    """Checks, before any work, that `path` can be written (creating its parent directories).

    Raises:
      IsADirectoryError / NotADirectoryError / PermissionError: naming `flag` and the path.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{flag} {str(path)!r} is a directory; give a file name")
    _make_directory(path.parent, flag, path)
    check_writable_dir(path.parent)
    return path


def make_run_dir(run_dir: str | Path) -> Path:
    """`mkdir -p run_dir`, an error naming --run-dir and the path.

    Raises:
      NotADirectoryError / PermissionError.
    """
    run_dir = Path(run_dir)
    _make_directory(run_dir, "--run-dir", run_dir)
    return run_dir


def check_output_dir(directory: str | Path, flag: str) -> Path:
    """Checks, before any work, that files can be written in `directory` (creating it and its
    parents); an existing directory's files are kept.

    Raises:
      NotADirectoryError / PermissionError: naming `flag` and the path.
    """
    directory = Path(directory)
    _make_directory(directory, flag, directory)
    check_writable_dir(directory)
    return directory


def _make_directory(directory: Path, flag: str, path: Path) -> None:
    """`mkdir -p directory`; an error names `flag` and `path` (and a file that is in the way)."""
    in_the_way = [p for p in (directory, *directory.parents) if p.exists() and not p.is_dir()]
    if in_the_way:
        where = "" if in_the_way[0] == path else f": {str(in_the_way[0])!r}"
        raise NotADirectoryError(f"{flag} {str(path)!r}{where} is a file, not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise PermissionError(f"{flag} {str(path)!r}: {error.strerror or error}") from None


def read_run_config(run_dir: str | Path) -> dict[str, Any]:
    """The config.json of an existing run (for --resume).

    Raises:
      FileNotFoundError: no run there. ValueError: config.json is not a run's config.
    """
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"--resume {str(run_dir)!r}: no run there (no config.json)")
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"--resume: {path} is not valid JSON ({error})") from None
    missing = [k for k in ("env", "seed", "config", "hparams") if k not in record]
    if missing:
        raise ValueError(f"--resume: {path} lacks {missing}; it is not a tdpo_jax run config")
    return record


SETTINGS_KEYS = ("env", "env_options", "seed", "config", "hparams", "x64")


def read_settings_file(path: str | Path) -> dict[str, Any]:
    """The run settings of a JSON file in a run's config.json layout (a run's own config.json,
    or `python -m tdpo_jax.hpo`'s best_config.json): its keys among SETTINGS_KEYS; others
    (device, budget, run options) are left out.

    Raises:
      FileNotFoundError: no such file. ValueError: not JSON, not an object, or none of the keys,
        or "config" / "hparams" / "env_options" not objects.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--config {str(path)!r}: no such file")
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"--config: {path} is not valid JSON ({error})") from None
    if not isinstance(record, dict) or not set(record) & set(SETTINGS_KEYS):
        raise ValueError(f"--config: {path} holds none of {list(SETTINGS_KEYS)}")
    for key in ("config", "hparams", "env_options"):
        if not isinstance(record.get(key, {}), dict):
            raise ValueError(f"--config: {path}: {key!r} must be an object of settings")
    try:  # the values inside config / hparams / env_options are checked where they are used
        if "env" in record:
            check_value("env", record["env"], str)
        if "x64" in record:
            check_value("x64", record["x64"], bool)
        if "seed" in record:
            check_seed(record["seed"])
    except ValueError as error:
        raise ValueError(f"--config: {path}: {error}") from None
    return {k: record[k] for k in SETTINGS_KEYS if k in record}


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Every complete row of a metrics.jsonl (a half-written last line is left out)."""
    rows = []
    path = Path(path)
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return rows


def truncate_metrics(path: str | Path, nbytes: int | None, iteration: int) -> None:
    """Cuts metrics.jsonl back to the checkpoint: to `nbytes` (the offset the checkpoint saved)
    if its last row there is `iteration`, else to the rows up to `iteration`."""
    path = Path(path)
    if not path.exists():
        path.write_text("")
        return
    data = path.read_bytes()
    if nbytes is not None and nbytes <= len(data):
        head = data[:nbytes].decode(errors="replace").splitlines()
        try:
            last = json.loads(head[-1])["iteration"] if head else 0
        except (json.JSONDecodeError, KeyError, TypeError):
            last = None
        if last == iteration:
            with open(path, "r+b") as f:
                f.truncate(nbytes)
            return
    kept = [row for row in read_rows(path) if row.get("iteration", 0) <= iteration]
    write_atomic(path, "".join(json.dumps(row) + "\n" for row in kept))
