"""Several processes, one program: JAX's multi-controller runtime, joined, checked and talked over.

A sweep or an HPO batch can span several processes (typically one per machine): every process
runs the same Python program, `jax.distributed.initialize` connects them through a coordinator
(process 0), `jax.devices()` then lists every process's devices and `sharding.lane_mesh` puts the
lanes on all of them. Nothing here is a transport of its own: the rendezvous is JAX's coordination
service, and the few host values the processes exchange (a settings digest, the proposals of an
HPO batch) go through `jax.experimental.multihost_utils`, i.e. XLA collectives (Gloo on the CPU,
JAX's default there; NCCL on GPUs).

    from tdpo_jax import processes, sweep
    processes.join("node0:1234", num_processes=2, process_id=0)  # before any JAX computation
    result = sweep.run_sweep(env, grid, seeds, iterations)     # lanes over both processes

What this module adds to `jax.distributed.initialize` is failing fast and in one line:

* the flags are checked before anything connects (HOST:PORT, a host that resolves, a process id
  in range, process 0's coordinator address on process 0's own machine, its port free);
* the rendezvous is bounded: JAX aborts the process with a C++ fatal error and a stack trace
  when its `initialization_timeout` runs out, so a watchdog reports first (`timeout_s`) with what
  it can tell (no coordinator at the address, or not every process came);
* `check_same(settings)` refuses processes started with different settings (they would run
  different programs and wait on each other forever), naming the fields that differ.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

RENDEZVOUS_MARGIN_S = 30
"""JAX's own initialization timeout is this much longer than the watchdog's, so ours speaks."""


def joined() -> bool:
    """True once this process is part of a group of more than one process."""
    import jax

    return jax.distributed.is_initialized() and jax.process_count() > 1


def parse_coordinator(address: str) -> tuple[str, int]:
    """'HOST:PORT' (IPv6 as '[::1]:PORT') → (host, port).

    Raises:
      ValueError: not HOST:PORT, or the port is not in 1 … 65535.
    """
    host, sep, port = address.rpartition(":")
    host = host.removeprefix("[").removesuffix("]")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"--coordinator {address!r} is not HOST:PORT with a port in 1 … 65535")
    return host, int(port)


def check_flags(coordinator: str | None, num_processes: int | None, process_id: int | None) -> None:
    """Checks what can be checked before connecting (None: left to JAX's cluster detection).

    Raises:
      ValueError: a malformed or unresolvable coordinator, a count < 1, an id out of range, or
        (on process 0) a coordinator address that is not this machine's or a port in use.
    """
    if num_processes is not None and num_processes < 1:
        raise ValueError(f"--num-processes {num_processes} must be ≥ 1")
    if process_id is not None and process_id < 0:
        raise ValueError(f"--process-id {process_id} must be ≥ 0")
    if num_processes is not None and process_id is not None and process_id >= num_processes:
        raise ValueError(
            f"--process-id {process_id} is out of range for --num-processes {num_processes}; "
            f"valid: 0 … {num_processes - 1}"
        )
    if coordinator is None:
        return
    host, port = parse_coordinator(coordinator)
    try:
        addresses = {info[4][0] for info in socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)}
    except OSError as error:
        raise ValueError(
            f"--coordinator {coordinator!r}: cannot resolve {host!r} ({error})"
        ) from None
    if process_id == 0:  # process 0 serves the coordinator: on its own machine, on a free port
        if not any(_is_local(address) for address in addresses):
            raise ValueError(
                f"--coordinator {coordinator!r} is not an address of this machine, but process 0 "
                "runs the coordinator: give every process the address of process 0's machine"
            )
        if _port_in_use(port):
            raise ValueError(
                f"--coordinator {coordinator!r}: port {port} is already in use on this machine "
                "(another group or program); pick another port"
            )


def _is_local(address: str) -> bool:
    """Whether this machine can bind `address` (i.e. it is one of its interfaces)."""
    family = socket.AF_INET6 if ":" in address else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((address, 0))
        except OSError:
            return False
    return True


def _port_in_use(port: int) -> bool:
    """Whether a listening socket already holds `port` (JAX binds the coordinator on [::])."""
    for family, address in ((socket.AF_INET6, "::"), (socket.AF_INET, "0.0.0.0")):
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((address, port))
            except OSError as error:
                if error.errno == 98:  # EADDRINUSE (an unavailable family is not "in use")
                    return True
    return False


def _answers(coordinator: str | None) -> bool | None:
    """Whether something accepts TCP connections at the coordinator (None: unknown address)."""
    if coordinator is None:
        return None
    host, port = parse_coordinator(coordinator)
    try:
        socket.create_connection((host, port), timeout=2).close()
    except OSError:
        return False
    return True


def _exit_now(message: str) -> None:
    """The default watchdog action: the message as one `error:` line, then exit status 2 (JAX
    would abort the process with a C++ fatal error a little later anyway)."""
    print(f"error: {message}", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(2)


def join(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    *,
    timeout_s: int = 60,
    local_device_ids: Sequence[int] | None = (),
    on_timeout: Callable[[str], None] = _exit_now,
) -> None:
    """`jax.distributed.initialize`, checked first and bounded by `timeout_s`.

    Call it before any JAX computation, in every process of the group. Arguments left None are
    read by JAX from the cluster's environment (SLURM, Open MPI, …; `JAX_COORDINATOR_ADDRESS`).

    Args:
      coordinator: 'HOST:PORT' of process 0's machine (process 0 serves the coordinator there).
      num_processes, process_id: the group's size and this process's place in it (0 … N−1).
      timeout_s: how long every process may take to join; then `on_timeout(message)` is called
        from a watchdog thread (the default prints one `error:` line and exits with status 2).
      local_device_ids: the devices this process uses; () (the default) every device of its
        machine (one process per machine), None JAX's choice (on SLURM: only the GPU numbered
        SLURM_LOCALID, i.e. one process per GPU; or the JAX_LOCAL_DEVICE_IDS variable).
    Raises:
      ValueError: bad flags (`check_flags`), timeout_s < 1, no cluster environment to read the
        missing ones from, or JAX already computing (it must come first).
    """
    import jax

    if timeout_s < 1:
        raise ValueError(f"--init-timeout {timeout_s} must be ≥ 1 (seconds)")
    check_flags(coordinator, num_processes, process_id)
    finished = threading.Event()

    def watchdog() -> None:
        if finished.wait(timeout_s):
            return
        answers = _answers(coordinator) if process_id != 0 else True
        who = f"at {coordinator}" if coordinator else "(address from the cluster environment)"
        if answers is False:
            reason = f"no coordinator answered {who}: is process 0 running there?"
        else:
            count = f"all {num_processes}" if num_processes else "all"
            reason = f"not {count} processes joined the coordinator {who}"
        on_timeout(
            f"{reason} (waited {timeout_s} s, --init-timeout; check --coordinator, "
            "--num-processes and each --process-id)"
        )

    threading.Thread(target=watchdog, name="join-watchdog", daemon=True).start()
    try:
        # local_device_ids=() restricts nothing but, being set, keeps JAX's SLURM detection
        # from restricting each process to one GPU (the one numbered SLURM_LOCALID).
        jax.distributed.initialize(
            coordinator,
            num_processes,
            process_id,
            local_device_ids=None if local_device_ids is None else list(local_device_ids),
            initialization_timeout=timeout_s + RENDEZVOUS_MARGIN_S,
        )
    except (ValueError, RuntimeError) as error:
        message = str(error).strip().splitlines()[0] if str(error).strip() else repr(error)
        if "should be defined" in message:  # nothing given and no cluster environment found
            message = (
                "no cluster environment to read the group from (SLURM, Open MPI, …); give "
                "--coordinator HOST:PORT --num-processes N --process-id I"
            )
        raise ValueError(f"cannot join the processes: {message}") from None
    finally:
        finished.set()


def broadcast(value: Any) -> Any:
    """Process 0's `value` (anything JSON can carry) on every process, through XLA collectives.

    Every process must call it at the same point of the program (the others' `value` is ignored).
    """
    import jax
    from jax.experimental import multihost_utils

    if jax.process_count() == 1:
        return value
    data = json.dumps(value).encode() if jax.process_index() == 0 else b""
    size = int(multihost_utils.broadcast_one_to_all(np.array(len(data), np.int64)))
    buffer = np.zeros(size, np.uint8)
    buffer[: len(data)] = np.frombuffer(data, np.uint8)
    return json.loads(bytes(multihost_utils.broadcast_one_to_all(buffer)).decode())


def check_same(settings: dict[str, Any], what: str = "settings") -> None:
    """Raises ValueError on every process unless all processes passed equal `settings`.

    Processes that run different programs would wait on each other's collectives forever; this
    compares a digest of each process's settings (one gather), and on a mismatch every process
    learns process 0's settings, so that each message names the fields that differ.
    """
    import jax
    from jax.experimental import multihost_utils

    if jax.process_count() == 1:
        return
    mine = json.loads(json.dumps(settings, sort_keys=True, default=str))
    digest = np.frombuffer(hashlib.sha256(json.dumps(mine).encode()).digest(), np.uint8)
    digests = np.asarray(multihost_utils.process_allgather(digest))  # [processes, 32]
    differ = [p for p in range(len(digests)) if not np.array_equal(digests[p], digests[0])]
    if not differ:
        return
    first = broadcast(mine)
    fields = sorted(k for k in first.keys() | mine.keys() if first.get(k) != mine.get(k))
    here = jax.process_index()
    if fields:
        detail = ", ".join(
            f"{k}: {mine.get(k)!r} here, {first.get(k)!r} on process 0" for k in fields
        )
        raise ValueError(f"process {here} was started with other {what} than process 0 ({detail})")
    raise ValueError(
        f"process(es) {', '.join(map(str, differ))} were started with other {what} than "
        "process 0; start every process with the same flags (only --process-id differs)"
    )
