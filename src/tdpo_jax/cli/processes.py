"""The multi-process flags of `sweep` and `hpo` and how a process of a group exits.

    python -m tdpo_jax.sweep ... --coordinator node0:1234 --num-processes 2 --process-id 0
    python -m tdpo_jax.sweep ... --coordinator node0:1234 --num-processes 2 --process-id 1
    srun python -m tdpo_jax.sweep ... --cluster      # SLURM: JAX reads the group from SLURM_*

A process of a group must not leave through Python's normal exit after an error: JAX's exit
handler waits at a shutdown barrier for every other process (up to minutes, then a fatal abort)
while they may be waiting on this one. So after its one `error:` line such a process ends at
once (`os._exit`), and the others see it gone at their next exchange. A normal end goes through
the barrier as usual, so that no process leaves while another still needs it.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable
from typing import Annotated, Any

import tyro

from tdpo_jax.cli import USER_ERRORS, run_or_exit


@dataclasses.dataclass(frozen=True)
class ProcessArgs:
    """Join a group of processes that split the lanes over all their devices (JAX's
    multi-controller runtime; README "Several machines")."""

    coordinator: str | None = None
    """HOST:PORT of process 0's machine, the same for every process of the group (process 0
    serves JAX's coordinator there). Giving it, --num-processes or --process-id joins a group."""
    num_processes: int | None = None
    """Processes in the group (typically one per machine); every process's devices carry lanes."""
    process_id: int | None = None
    """This process's place in the group: 0 … num_processes−1 (0 writes the table/JSON)."""
    cluster: bool = False
    """Join the group the cluster's environment describes (SLURM: SLURM_NTASKS, SLURM_PROCID,
    the first node of SLURM_STEP_NODELIST; Open MPI; …), as `jax.distributed.initialize` reads
    it; the three flags above override what it reads."""
    init_timeout: int = 60
    """Seconds every process may take to join the group; then a one-line error."""

    def joins(self) -> bool:
        """Whether these flags ask for a group of processes."""
        given = (self.coordinator, self.num_processes, self.process_id)
        return self.cluster or any(value is not None for value in given)


GroupFlags = Annotated[ProcessArgs, tyro.conf.OmitArgPrefixes]
"""A command's `processes` field: the flags above without a prefix, in their own help group."""


def join(args: ProcessArgs) -> None:
    """Joins the group the flags describe (nothing without them); a bad flag is an `error:`
    line and exit 2, before anything is computed.

    JAX_LOCAL_DEVICE_IDS in the environment picks this process's devices as JAX reads it;
    otherwise a process uses every device of its machine (one process per machine).
    """
    if not args.joins():
        return
    from tdpo_jax import processes

    local = None if os.environ.get("JAX_LOCAL_DEVICE_IDS") else ()
    run_or_exit(
        lambda: processes.join(
            args.coordinator, args.num_processes, args.process_id,
            timeout_s=args.init_timeout, local_device_ids=local, on_timeout=_leave,
        )
    )  # fmt: skip


def shared_settings(args: Any, leave_out: tuple[str, ...] = ()) -> dict[str, Any]:
    """The flags every process of a group must share: all but --process-id, --init-timeout
    and the fields in `leave_out` (e.g. paths that only process 0 writes)."""
    flags = {k: v for k, v in dataclasses.asdict(args).items() if k not in leave_out}
    group = {
        k: v for k, v in flags.pop("processes").items() if k not in ("process_id", "init_timeout")
    }
    return {**flags, **group}


def run_in_group(fn: Callable[[], Any]) -> Any:
    """`run_or_exit(fn)`; in a group of processes every way out but a normal return prints one
    `error:` line and ends this process at once (see the module docstring): a user error exits
    2 (or its own `exit_status`, as `run_or_exit`: 3, 4), a collective that failed because
    another process is gone 1, Ctrl-C 130; a stop request served by `run_stoppable` (which said
    what it kept) exits with its signal's status, 130 / 143."""
    from tdpo_jax import processes

    if not processes.joined():
        return run_or_exit(fn)
    import jax

    from tdpo_jax.rundir.signals import StopRequested, command_handlers, restore_handlers

    previous = command_handlers()  # as run_or_exit: SIGTERM exits 143, a late one is only said
    try:
        return fn()
    except SystemExit as stop:  # a message was printed already
        _flush_and_end(stop.code if isinstance(stop.code, int) else 1)
    except StopRequested as stop:
        _flush_and_end(stop.exit_status)
    except KeyboardInterrupt:
        _say("interrupted; the other processes of the group stop as well")
        _flush_and_end(130)
    except Exception as error:  # noqa: BLE001 - no way out may wait at JAX's exit barrier
        line = (str(error).strip().splitlines() or [type(error).__name__])[0]
        if _peer_gone(error):
            _say(
                f"process {jax.process_index()} of {jax.process_count()}: another process of the "
                f"group stopped or was cut off ({line}); start the whole group again"
            )
            _flush_and_end(1)
        _say(line if isinstance(error, USER_ERRORS) else f"{type(error).__name__}: {line}")
        _flush_and_end(getattr(error, "exit_status", 2) if isinstance(error, USER_ERRORS) else 1)
    finally:
        restore_handlers(previous)


def _peer_gone(error: Exception) -> bool:
    """Whether `error` is a cross-process exchange that failed (Gloo/NCCL, the coordinator)."""
    text = str(error)
    markers = ("Gloo", "NCCL", "Connection reset", "Connection refused", "UNAVAILABLE")
    return type(error).__name__ == "JaxRuntimeError" or any(m in text for m in markers)


def _say(message: str) -> None:
    print(f"error: {' '.join(message.split())}", file=sys.stderr)


def _leave(message: str) -> None:
    """The join watchdog's action: the error line, then exit 2 at once."""
    _say(message)
    _flush_and_end(2)


def _flush_and_end(status: int) -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
