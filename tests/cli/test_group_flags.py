"""Bad multi-process input is one clear `error:` line within seconds, never a hang: a malformed,
unresolvable or foreign coordinator, a process id out of range, nobody at the coordinator, a
group that never fills, processes started with different settings, no cluster to read."""

import os
import re
import socket
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from support.cli import run_module

from tdpo_jax.cli import hpo, sweep

TINY = ["--env", "pendulum", "--iterations", "1", "--set", "num_pairs=4", "horizon=20",
        "line_search_states=2"]  # fmt: skip


def free_port():
    with socket.socket() as probe:
        probe.bind(("localhost", 0))
        return probe.getsockname()[1]


@pytest.mark.parametrize("main", [sweep.main, hpo.main])
@pytest.mark.parametrize(
    "flags, message",
    [
        (["--coordinator", "localhost:1", "--num-processes", "2", "--process-id", "2"],
         r"--process-id 2 is out of range for --num-processes 2; valid: 0 … 1"),
        (["--coordinator", "localhost:1", "--num-processes", "0", "--process-id", "0"],
         r"--num-processes 0 must be ≥ 1"),
        (["--coordinator", "localhost", "--num-processes", "2", "--process-id", "1"],
         r"--coordinator 'localhost' is not HOST:PORT"),
        (["--coordinator", "localhost:70000", "--num-processes", "2", "--process-id", "1"],
         r"port in 1 … 65535"),
        (["--coordinator", "nosuch.invalid:1234", "--num-processes", "2", "--process-id", "1"],
         r"cannot resolve 'nosuch.invalid'"),
        (["--coordinator", "192.0.2.1:1234", "--num-processes", "2", "--process-id", "0"],
         r"is not an address of this machine, but process 0 runs the coordinator"),
        (["--init-timeout", "0", "--num-processes", "2", "--process-id", "0"],
         r"--init-timeout 0 must be ≥ 1"),
        (["--num-processes", "2", "--process-id", "0", "--process-id", "1"],
         r"--process-id is given more than once"),
    ],
)  # fmt: skip
def test_bad_group_flags_are_refused_before_connecting(main, flags, message, capsys):
    with pytest.raises(SystemExit) as stop:
        main([*TINY, *flags])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and len(err.strip().splitlines()) == 1, err
    assert re.search(message, err), err


def test_a_coordinator_port_in_use_is_refused(capsys):
    with socket.socket() as taken:
        taken.bind(("", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(SystemExit):
            sweep.main([*TINY, "--coordinator", f"localhost:{port}", "--num-processes", "2",
                        "--process-id", "0"])  # fmt: skip
    assert f"port {port} is already in use on this machine" in capsys.readouterr().err


def one_error_line(run):
    lines = [line for line in run.stderr.splitlines() if not line.startswith("[Gloo]")]
    assert run.returncode == 2, run.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("error: "), run.stderr[-2000:]
    return lines[0]


@pytest.mark.parametrize(
    "process_id, message",
    [(1, "no coordinator answered at localhost:{port}: is process 0 running there?"),
     (0, "not all 2 processes joined the coordinator at localhost:{port}")],
)  # fmt: skip
def test_a_group_that_does_not_come_together_ends_within_the_timeout(process_id, message):
    port = free_port()
    start = time.monotonic()
    run = run_module("tdpo_jax.sweep", *TINY, "--coordinator", f"localhost:{port}",
                     "--num-processes", "2", "--process-id", str(process_id),
                     "--init-timeout", "2", timeout=120)  # fmt: skip
    assert message.format(port=port) in one_error_line(run)
    assert "waited 2 s, --init-timeout" in run.stderr
    assert time.monotonic() - start < 60  # the import of JAX, then 2 s


def test_no_cluster_environment_is_a_clear_error():
    env = {k: v for k, v in os.environ.items() if not k.startswith(("SLURM", "OMPI"))}
    run = run_module("tdpo_jax.hpo", *TINY, "--cluster", env=env, timeout=120)
    assert "no cluster environment to read the group from" in one_error_line(run)


def test_processes_started_with_different_settings_are_refused_by_each():
    port = free_port()
    group = ["--coordinator", f"localhost:{port}", "--num-processes", "2"]
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(
            lambda i: run_module("tdpo_jax.sweep", *TINY, *group, "--process-id", str(i),
                                 "--seeds", str(2 + i), timeout=180),
            range(2),
        ))  # fmt: skip
    assert "process(es) 1 were started with other flags than process 0" in one_error_line(runs[0])
    assert (
        "process 1 was started with other flags than process 0 (seeds: 3 here, 2 on process 0)"
        in one_error_line(runs[1])
    )
