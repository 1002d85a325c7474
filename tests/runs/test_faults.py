"""What a run survives (issue 19), as a user would meet it, in subprocesses: a full disk while
metrics, TensorBoard or a checkpoint are written; the run directory turned read-only mid-run;
kill -9 at several moments (one inside a checkpoint write), two resumes at once and a double
Ctrl-C, on one run that is resumed after each to the same bits as an uninterrupted run.

Each fault must end the process (no hang) with one `error:` line and its exit status, keep what
was written before, and leave a run that `--resume` finishes. The children share a persistent
JAX compilation cache (`child_env`), so each program compiles once for the module.
"""

import random
import signal
import time
from pathlib import Path

import chex
import pytest
from support.cli import (
    Child,
    compile_cache_env,
    file_size_limit,
    run_module,
    set_writable,
    wait_for,
    without_root_override,
)

from tdpo_jax.cli import train
from tdpo_jax.policy import load_policy
from tdpo_jax.rundir.directory import read_rows

ITERATIONS = 80
SMALL = ["--env", "pendulum", "--num-pairs", "4", "--horizon", "20", "--line-search-states", "2",
         "--iterations", str(ITERATIONS)]  # fmt: skip
TIMING_KEYS = ("wall_time_s", "elapsed_s")


@pytest.fixture(scope="module")
def child_env(tmp_path_factory):
    return compile_cache_env(tmp_path_factory.mktemp("jax_cache"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory, child_env):
    """The uninterrupted run every faulted run must end equal to."""
    root = tmp_path_factory.mktemp("reference")
    result = run_module("tdpo_jax.train", *SMALL, "--log", "none", "--run-dir", "run",
                        cwd=root, env=child_env)  # fmt: skip
    assert result.returncode == 0, result.stderr
    return root / "run"


def untimed(rows):
    return [{k: v for k, v in row.items() if k not in TIMING_KEYS} for row in rows]


def assert_same_end(run, reference):
    policy, expected = (load_policy(d / "policy.npz") for d in (run, reference))
    chex.assert_trees_all_equal(policy, expected)
    rows = read_rows(run / "metrics.jsonl")
    assert [r["iteration"] for r in rows] == list(range(1, ITERATIONS + 1))
    assert untimed(rows) == untimed(read_rows(reference / "metrics.jsonl"))
    assert not (run / "policy_interrupted.npz").exists()  # removed once the run completed


def error_lines(output):
    assert "Traceback" not in output, output
    return [line for line in output.splitlines() if line.startswith("error:")]


def row_count(run):
    path = Path(run) / "metrics.jsonl"
    return len(path.read_text().splitlines()) if path.exists() else 0


def writing_checkpoint(run):
    return any("tmp" in p.name for p in (Path(run) / "checkpoint").glob("*"))


def test_a_full_disk_under_metrics_and_tensorboard_stops_the_run_cleanly(
    tmp_path, child_env, reference
):
    # Every file limited to 40 KiB: metrics.jsonl and the TensorBoard events (the default sink)
    # reach it near iteration 50. TensorBoard's own writer thread once died there and the next
    # flush waited forever, SIGTERM and Ctrl-C ignored.
    args = [*SMALL, "--chunk", "10", "--checkpoint-every", "10", "--run-dir", "run"]
    start = time.monotonic()
    result = run_module("tdpo_jax.train", *args, cwd=tmp_path, env=child_env, timeout=240,
                        fault=file_size_limit(40))  # fmt: skip
    assert time.monotonic() - start < 200
    assert result.returncode == 4, result.stdout + result.stderr
    (line,) = error_lines(result.stderr)
    assert "metrics.jsonl" in line and "File too large" in line and "--resume" in line
    run = tmp_path / "run"
    rows = read_rows(run / "metrics.jsonl")  # complete rows only, up to the last whole chunk
    assert rows and len(rows) % 10 == 0 and row_count(run) == len(rows)
    assert max(int(p.name) for p in (run / "checkpoint").iterdir()) == len(rows)
    result = run_module("tdpo_jax.train", "--resume", "run", cwd=tmp_path, env=child_env)
    assert result.returncode == 0, result.stderr
    assert_same_end(run, reference)


def test_a_full_disk_during_a_checkpoint_write_is_one_line_and_no_leftover(tmp_path, child_env):
    # 12 KiB: the first checkpoint's array file does not fit, metrics.jsonl does for a while.
    args = [*SMALL, "--log", "none", "--checkpoint-every", "1", "--run-dir", "run"]
    result = run_module("tdpo_jax.train", *args, cwd=tmp_path, env=child_env, timeout=240,
                        fault=file_size_limit(12))  # fmt: skip
    assert result.returncode == 4, result.stdout + result.stderr
    (line,) = error_lines(result.stderr)
    assert "checkpoint" in line and "File too large" in line
    assert len((result.stdout + result.stderr).splitlines()) < 20  # orbax's tracebacks: none
    run = tmp_path / "run"
    assert not writing_checkpoint(run)  # the temporary checkpoint is removed
    rows = read_rows(run / "metrics.jsonl")
    assert rows and [r["iteration"] for r in rows] == list(range(1, len(rows) + 1))


def test_a_run_dir_turned_read_only_mid_run_stops_cleanly_and_resumes(
    tmp_path, child_env, reference
):
    run = tmp_path / "run"
    args = [*SMALL, "--chunk", "1", "--checkpoint-every", "1", "--run-dir", "run"]
    child = Child(args, tmp_path, child_env, fault=without_root_override())
    assert wait_for(lambda: row_count(run) >= 5)
    set_writable(run, False)
    code, out = child.finish(timeout=120)
    set_writable(run, True)
    assert code == 4, out
    (line,) = error_lines(out)
    assert "Permission denied" in line and "--resume" in line
    code, out = Child(["--resume", "run"], tmp_path, child_env).finish()
    assert code == 0, out
    assert_same_end(run, reference)


@pytest.mark.slow
def test_kills_two_writers_and_a_double_ctrl_c_each_resumed_to_the_same_end(
    tmp_path, child_env, reference, capsys
):
    """One run, interrupted in turn and resumed after each: kill -9 at a seeded random moment,
    kill -9 inside a checkpoint write, a second resume and an --overwrite while it runs (both
    refused, naming the writer), two SIGINTs 50 ms apart, a SIGTERM, and kill -9 just after a
    resume; it ends with the uninterrupted run's bits. (This is the kill -9 / SIGTERM / resume
    test that tests/runs/test_runs.py held before, grown.)"""
    run = tmp_path / "run"
    first, second = sorted(random.Random(19).sample(range(3, 40), 2))
    args = [*SMALL, "--chunk", "1", "--checkpoint-every", "1", "--log", "none"]
    child = Child([*args, "--run-dir", "run"], tmp_path, child_env)
    assert wait_for(lambda: row_count(run) >= first)
    child.proc.kill()  # kill -9 between checkpoints
    child.finish()

    child = Child(["--resume", "run"], tmp_path, child_env)
    assert wait_for(lambda: child.said("resuming") and writing_checkpoint(run))
    child.proc.kill()  # kill -9 while orbax writes a checkpoint
    child.finish()

    child = Child(["--resume", "run"], tmp_path, child_env)
    assert wait_for(lambda: child.said("resuming") and row_count(run) >= second)
    # Two more writers while it runs, through the command line in this process (quick, so the
    # run is still going): both refused, naming the writer, before they touch anything.
    for attempt in (["--resume", str(run)], [*args, "--run-dir", str(run), "--overwrite"]):
        with pytest.raises(SystemExit) as stop:
            train.main(attempt)
        (line,) = error_lines(capsys.readouterr().err)
        assert stop.value.code == 2 and "being written by another process" in line
        assert f"pid {child.proc.pid}" in line
    child.proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    child.proc.send_signal(signal.SIGINT)  # during the first one's save, or just after it
    code, out = child.finish()
    assert code == 128 + signal.SIGINT, out
    assert "Traceback" not in out and "--resume run" in out
    assert (run / "policy_interrupted.npz").exists()
    saved = max(int(p.name) for p in (run / "checkpoint").iterdir())
    assert saved == row_count(run) >= second  # the state at the stop, and its rows, kept

    child = Child(["--resume", "run"], tmp_path, child_env)
    assert wait_for(lambda: child.said("resuming") and row_count(run) >= saved + 3)
    child.proc.send_signal(signal.SIGTERM)  # graceful: saves the last completed state
    code, out = child.finish()
    assert code == 128 + signal.SIGTERM, out
    assert "SIGTERM" in out and "--resume run" in out and "Traceback" not in out
    saved = max(int(p.name) for p in (run / "checkpoint").iterdir())

    child = Child(["--resume", "run"], tmp_path, child_env)
    assert wait_for(lambda: child.said("resuming") and row_count(run) >= saved + 3)
    child.proc.kill()  # kill -9 once more, just after a resume
    child.finish()
    code, out = Child(["--resume", "run"], tmp_path, child_env).finish()
    assert code == 0, out
    assert_same_end(run, reference)
