"""Saving and restoring training state with orbax (the only module that imports orbax).

`RunCheckpoints` keeps a run's periodic checkpoints with orbax's `CheckpointManager`: each step
directory holds the whole `TrainState` and a JSON record (the run's config, the iteration, env
steps and the metrics.jsonl offset reached), is written synchronously between chunks,
appears atomically (orbax writes a temporary directory and renames it when complete, so a kill
during a write leaves the previous checkpoints intact) and only the last `keep` are kept.
`checkpoint_policy` reads the policy of one checkpoint (evaluate and render take one).

orbax is imported inside the functions: it pulls in tensorstore, which a run that saves no
checkpoint (`--no-checkpoint`) never needs.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import shutil
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from tdpo_jax.iteration import TrainState
from tdpo_jax.policy import Params, params_from_arrays


def save_train_state(path: str | Path, state: TrainState) -> Path:
    """Writes `state` (the whole pytree: params, explorer, key, counters) to directory `path`."""
    import orbax.checkpoint as ocp

    path = Path(path).absolute()
    with ocp.StandardCheckpointer() as checkpointer:
        checkpointer.save(path, jax.device_get(state), force=True)
    return path


def load_train_state(path: str | Path, like: TrainState) -> TrainState:
    """Restores a state saved by `save_train_state`; `like` gives the structure, shapes, dtypes.

    Raises:
      FileNotFoundError: no checkpoint at `path`.
    """
    import orbax.checkpoint as ocp

    path = Path(path).absolute()
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    with ocp.StandardCheckpointer() as checkpointer:
        restored = checkpointer.restore(path, _abstract(like))
    return _as_fresh(like, restored)


def checkpoint_policy(step_dir: str | Path, dtype: Any = None) -> Params:
    """The policy saved in one of a run's checkpoints, `<run>/checkpoint/<iteration>`: to
    evaluate or render an iteration before the last (the run's policy.npz is its final one).
    Read without the run's settings: the checkpoint's parameters are the policy's own layer
    dict. `dtype`: the parameters' (None: as saved).

    Raises:
      FileNotFoundError: no checkpoint step there. ValueError: it cannot be read, or holds no
        policy MLP.
    """
    import orbax.checkpoint as ocp

    step_dir = Path(step_dir).absolute()
    state_dir = step_dir / "state"
    if not state_dir.is_dir():
        raise FileNotFoundError(
            f"{step_dir} is no checkpoint of a run (expected <run>/checkpoint/<iteration>, a "
            f"directory holding 'state'){_checkpoints_near(step_dir)}"
        )
    _quiet_orbax()
    try:
        with ocp.StandardCheckpointer() as checkpointer:
            restored = checkpointer.restore(state_dir)
    except Exception as error:  # orbax/tensorstore raise many types for a damaged file
        _silence_closed_loop_callbacks()
        raise ValueError(f"checkpoint {step_dir} cannot be read: {_first_line(error)}") from error
    layers = restored.get("params") if isinstance(restored, dict) else None
    if not isinstance(layers, dict):
        raise ValueError(f"checkpoint {step_dir} holds no policy parameters ('params')")
    flat = {
        f"{layer}.{kind}": np.asarray(value)
        for layer, arrays in layers.items()
        for kind, value in (arrays.items() if isinstance(arrays, dict) else [("?", arrays)])
    }
    return params_from_arrays(flat, dtype, source=f"checkpoint {step_dir}")


def _checkpoints_near(path: Path) -> str:
    """'; the checkpoints there: 1, 2 (e.g. <dir>/2)' for the run or checkpoint directory given
    (or the one beside it) instead of a step, else ''."""
    for directory in (path, path / "checkpoint", path.parent):
        steps = sorted(int(p.name) for p in directory.glob("*") if p.name.isdigit())
        steps = [step for step in steps if (directory / str(step) / "state").is_dir()]
        if steps:
            listed = ", ".join(map(str, steps))
            return f"; the run's checkpoints: {listed} (e.g. {directory / str(steps[-1])})"
    return ""


def _as_fresh(like: TrainState, restored: Any) -> TrainState:
    """The restored leaves in `like`'s structure, placed as a fresh run's state is: orbax gives
    arrays committed to a device, and a committed input is another jit signature (and another
    persistent-cache key) than the uncommitted state a new run starts from, so a resumed run
    compiled its chunk anew instead of reading the one its first call had cached (~100 s of a
    GPU with the rollout kernel)."""
    leaves = [jnp.asarray(np.asarray(leaf)) for leaf in jax.tree.leaves(restored)]
    return jax.tree.unflatten(jax.tree.structure(like), leaves)


def _abstract(like: TrainState) -> Any:
    import orbax.checkpoint as ocp

    return jax.tree.map(ocp.utils.to_shape_dtype_struct, like)


class CheckpointError(OSError):
    """A checkpoint could not be written (a full disk, a read-only directory); the checkpoints
    written before it are intact and its temporary directory is removed."""


class RunCheckpoints:
    """A run's checkpoints under `directory` (orbax `CheckpointManager`, steps = iterations).

    A run makes this from its `RunOptions` (keep_checkpoints, checkpoint_every_s,
    checkpoint_every, whose defaults live there); made with the defaults below it only reads.

    Args:
      directory: where the step directories go (<run_dir>/checkpoint).
      record: JSON-ready dict saved with every checkpoint (the run's config.json content).
      keep: how many of the latest checkpoints to keep (None: all).
      every_s: save when this many wall seconds passed since the last save (None: never by time).
      every_iterations: save every this many iterations (None: never by count).
    """

    def __init__(
        self,
        directory: str | Path,
        record: dict[str, Any] | None = None,
        keep: int | None = None,
        every_s: float | None = None,
        every_iterations: int | None = None,
    ) -> None:
        import orbax.checkpoint as ocp

        _quiet_orbax()
        self.directory = Path(directory).absolute()
        self.record = dict(record or {})
        self.every_s, self.every_iterations = every_s, every_iterations
        options = ocp.CheckpointManagerOptions(
            max_to_keep=keep,
            create=True,
            # Synchronous: a run's state is kilobytes, so an asynchronous save gains nothing, and
            # a failed one (a full disk, a read-only directory) left orbax's commit threads
            # waiting for signals that never came, which held the process at exit forever.
            enable_async_checkpointing=False,
            cleanup_tmp_directories=True,  # what a kill during a write left behind
        )
        self.manager = ocp.CheckpointManager(self.directory, options=options)
        self.last_save = time.monotonic()

    def due(self, iteration: int) -> bool:
        """Whether a checkpoint is due after `iteration` (by iteration count or wall time)."""
        if self.every_iterations and iteration % self.every_iterations == 0:
            return True
        return self.every_s is not None and time.monotonic() - self.last_save >= self.every_s

    def save(self, state: TrainState, progress: dict[str, Any], wait: bool = False) -> None:
        """Saves `state` with `progress` (iteration, env steps, metrics offset) and the run
        record (synchronously; `wait` is kept for callers written for asynchronous saves).

        Raises:
          CheckpointError: the write failed (its temporary directory removed).
        """
        import orbax.checkpoint as ocp

        step = int(state.iteration)
        if step in self.manager.all_steps():
            return  # already saved (the final state right after a periodic save)
        record = {**self.record, **progress}
        with self._failure(f"saving checkpoint {step} in {self.directory}"):
            self.manager.save(
                step,
                args=ocp.args.Composite(
                    state=ocp.args.StandardSave(jax.device_get(state)),
                    record=ocp.args.JsonSave(record),
                ),
                force=True,
            )
        self.last_save = time.monotonic()
        if wait:
            self.wait()

    def wait(self) -> None:
        """Blocks until every started save is on disk.

        Raises:
          OSError: a save failed (a full disk, a directory that went away).
        """
        with self._failure(f"writing a checkpoint in {self.directory}"):
            self.manager.wait_until_finished()

    @contextlib.contextmanager
    def _failure(self, what: str) -> Iterator[None]:
        """orbax's many exception types (and long messages) for a failed write become one
        CheckpointError of one line; the failed step's temporary directory is removed."""
        try:
            yield
        except Exception as error:
            self._remove_temporary()
            raise CheckpointError(f"{what} failed: {_first_line(error)}") from error

    def _remove_temporary(self) -> None:
        for path in self.directory.glob("*.orbax-checkpoint-tmp*"):
            shutil.rmtree(path, ignore_errors=True)

    def delete(self, step: int) -> None:
        """Removes checkpoint `step` (one that cannot be read: the step is saved again when the
        resumed run reaches it)."""
        self.manager.delete(step)

    def steps(self) -> list[int]:
        """Iterations of the complete checkpoints on disk, oldest first."""
        return sorted(self.manager.all_steps())

    def restore(self, step: int, like: TrainState) -> tuple[TrainState, dict[str, Any]]:
        """(state, record) of checkpoint `step`; `like` gives the structure, shapes and dtypes.

        Raises:
          ValueError: the checkpoint cannot be read (damaged, or of another structure).
        """
        import orbax.checkpoint as ocp

        try:
            restored = self.manager.restore(
                step,
                args=ocp.args.Composite(
                    state=ocp.args.StandardRestore(_abstract(like)),
                    record=ocp.args.JsonRestore(),
                ),
            )
        except Exception as error:  # orbax/tensorstore raise many types for a damaged file
            _silence_closed_loop_callbacks()
            raise ValueError(
                f"checkpoint {self.directory / str(step)} cannot be read: {_first_line(error)}"
            ) from error
        state = _as_fresh(like, restored.state)
        return state, dict(restored.record)

    def close(self) -> None:
        """Waits for pending saves and releases orbax's resources."""
        try:
            self.wait()
        finally:
            self.manager.close()


def _first_line(error: BaseException) -> str:
    """The cause of an orbax/tensorstore error in a few words: the OS error it names (e.g. "No
    space left on device"), else its first line, at most 200 characters."""
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    text = str(error)
    code = re.search(r"os_error_code='?(\d+)", text)
    if code:
        return os.strerror(int(code.group(1)))
    return (text.strip().splitlines() or [type(error).__name__])[0][:200]


def _silence_closed_loop_callbacks() -> None:
    """After a failed restore, tensorstore reads still in flight finish later and post their
    results to the asyncio loop that orbax has already closed; each then reports "RuntimeError:
    Event loop is closed" through `sys.unraisablehook` (a traceback each, dozens of them, even at
    exit). Those, and only those, are dropped: the restore's own error is what the user sees."""
    previous = sys.unraisablehook
    if getattr(previous, "_tdpo_jax_filter", False):
        return

    def hook(unraisable: Any) -> None:
        value = unraisable.exc_value
        if isinstance(value, RuntimeError) and str(value) == "Event loop is closed":
            return
        previous(unraisable)

    hook._tdpo_jax_filter = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook


def _quiet_orbax() -> None:
    """orbax and tensorstore log every save at INFO/WARNING through absl, and a failed
    background write as an ERROR with its traceback (one per thread involved: 190 lines for one
    full disk); a run prints its own one line per checkpoint, and per failure, instead."""
    for name in ("absl", "orbax", "jax._src.distributed"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
