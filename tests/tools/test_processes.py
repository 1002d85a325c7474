"""Sweeps and HPO batches over two and four real local processes (JAX's multi-controller runtime
on the CPU: a localhost coordinator, Gloo collectives) against one process: every lane the same
bits, each process its own lanes' files, process 0 alone the table, the JSON and the study."""

import json
import os
import socket
from concurrent.futures import ThreadPoolExecutor

import pytest
from support.cli import run_module

# 2 settings × 4 seeds = 8 lanes: blocks of 2 lanes on each of 4 processes, of 4 on each of 2,
# all 8 on one device for the reference.
SWEEP = ["--env", "pendulum", "--iterations", "2", "--grid", "cg_damping=0.1,2", "--seeds", "4",
         "--set", "num_pairs=4", "horizon=20", "line_search_states=2",
         "--progress-every", "1"]  # fmt: skip
HPO = ["--env", "pendulum", "--iterations", "1", "--seeds", "2", "--eval-episodes", "2",
       "--trials", "4", "--batch", "2", "--space", "cg_damping=0.01:1",
       "--set", "horizon=20", "num_pairs=4", "line_search_states=2"]  # fmt: skip


def free_port():
    with socket.socket() as probe:
        probe.bind(("localhost", 0))
        return probe.getsockname()[1]


def run_group(module, count, *args, cwd, per_process=lambda i: [], slurm=False, timeout=600):
    """`count` processes of one group (localhost coordinator), started together; their runs.
    With `slurm`, each learns the group as under `srun` (SLURM_* variables and --cluster)."""
    port = free_port()

    def one(i):
        if slurm:  # JAX's SLURM detection: the first node of the step, the port JAX is told
            env = {**os.environ, "SLURM_JOB_ID": "4321", "SLURM_STEP_NODELIST": "localhost",
                   "SLURM_NTASKS": str(count), "SLURM_PROCID": str(i), "SLURM_LOCALID": str(i),
                   "JAX_COORDINATOR_PORT": str(port)}  # fmt: skip
            group = ["--cluster"]
        else:
            env = None
            group = ["--coordinator", f"localhost:{port}", "--num-processes", str(count),
                     "--process-id", str(i)]  # fmt: skip
        return run_module(module, *args, *group, *per_process(i), cwd=cwd, env=env,
                          timeout=timeout)  # fmt: skip

    with ThreadPoolExecutor(count) as pool:
        return list(pool.map(one, range(count)))


@pytest.fixture(scope="module")
def one_process_sweep(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("one")
    run = run_module("tdpo_jax.sweep", *SWEEP, "--out-dir", "out", cwd=cwd)
    assert run.returncode == 0, run.stderr
    return json.loads((cwd / "out" / "sweep.json").read_text()), run.stdout


@pytest.mark.slow
@pytest.mark.parametrize("count, slurm", [(2, True), (4, False)], ids=["2-slurm", "4-flags"])
def test_a_sweep_over_processes_gives_each_lane_one_process_bits(count, slurm, tmp_path,
                                                                 one_process_sweep):  # fmt: skip
    """2 processes told the group by SLURM's variables (as `srun ... --cluster`), 4 by flags."""
    reference, reference_stdout = one_process_sweep
    runs = run_group("tdpo_jax.sweep", count, *SWEEP, "--out-dir", "out", cwd=tmp_path,
                     slurm=slurm)  # fmt: skip
    for i, run in enumerate(runs):
        assert run.returncode == 0, f"process {i}: {run.stderr[-3000:]}"
    result = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert result["payoff_curves"] == reference["payoff_curves"]  # JSON floats: every bit
    assert result["points"] == reference["points"]
    assert result["device"] == f"cpu:cpu ×{count} over {count} processes"
    assert result["processes"] == count and reference["processes"] == 1
    # each process wrote its own lanes' files (blocks of 8 / count lanes), the same numbers
    block = 8 // count
    for lane in range(8):
        record = json.loads((tmp_path / "out" / "lanes" / f"lane-{lane:04d}.json").read_text())
        assert record["process"] == lane // block
        assert record["payoff_curve"] == reference["payoff_curves"][lane]
    # process 0 alone prints the table (the one process's table) and writes sweep.json
    assert "initial     final" in runs[0].stdout and all(
        "initial     final" not in run.stdout for run in runs[1:]
    )
    assert _table(runs[0].stdout) == _table(reference_stdout)
    for i, run in enumerate(runs[1:], start=1):
        assert (
            f"process {i} of {count}: lanes {i * block}-{(i + 1) * block - 1} trained" in run.stdout
        )
        assert f"process {i}: it      2 | {block} lanes" in run.stdout  # its own lanes' progress


def _table(stdout):
    """The table rows of a sweep's output (header and one line per lane)."""
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if "initial     final" in line)
    return lines[start : start + 9]


@pytest.mark.slow
def test_hpo_batches_over_two_processes_equal_the_one_process_study(tmp_path):
    """The batches' lanes split over 2 processes: every trial's value and parameters are those
    of the one-process study (so TPE proposed the same points too); process 0 alone talks to the
    study (a journal file) and writes the outputs."""
    one = run_module("tdpo_jax.hpo", *HPO, "--storage", "journal:one/s.log", "--out-dir", "one",
                     cwd=tmp_path)  # fmt: skip
    assert one.returncode == 0, one.stderr
    runs = run_group("tdpo_jax.hpo", 2, *HPO, "--storage", "journal:two/s.log",
                     cwd=tmp_path, per_process=lambda i: ["--out-dir", f"two-{i}"])  # fmt: skip
    for i, run in enumerate(runs):
        assert run.returncode == 0, f"process {i}: {run.stderr[-3000:]}"
    rows = {name: json.loads((tmp_path / name / "trials.json").read_text()) for name in
            ("one", "two-0")}  # fmt: skip
    assert [(r["number"], r["value"], r["params"]) for r in rows["two-0"]] == [
        (r["number"], r["value"], r["params"]) for r in rows["one"]
    ]
    assert len(rows["one"]) == 4 and all(r["state"] == "COMPLETE" for r in rows["one"])
    assert "cpu:cpu ×2 over 2 processes" in runs[0].stdout
    assert "process 1: trained 2 batch(es); search over" in runs[1].stdout
    assert not (tmp_path / "two-1").exists()  # only process 0 writes the outputs
