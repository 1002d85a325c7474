"""Ctrl-C and SIGTERM on the tools whose work is one compiled program or a library's loop: the
sweep keeps every lane's curve so far, the search its finished trials, the comparison its
finished runs; each exits 130 / 143 within seconds, without a traceback."""

import json
import signal
import time

import pytest
from support.cli import Child, compile_cache_env, wait_for

SMALL = ["--set", "num_pairs=4", "--set", "horizon=20", "--set", "line_search_states=2"]


@pytest.fixture(scope="module")
def child_env(tmp_path_factory):
    return compile_cache_env(tmp_path_factory.mktemp("jax_cache"))


def stop(child, signum, after):
    """Sends `signum` once `after` holds; returns (exit status, output, seconds to exit)."""
    assert wait_for(after, timeout=300), "".join(child.lines)
    sent = time.monotonic()
    child.proc.send_signal(signum)
    code, out = child.finish(timeout=60)
    return code, out, time.monotonic() - sent


@pytest.mark.slow
def test_a_stopped_sweep_keeps_every_lanes_curve_so_far(tmp_path, child_env):
    args = ["--env", "pendulum", *SMALL, "--seeds", "2", "--grid", "cg_damping=0.01,0.1",
            "--iterations", "1000000", "--progress-every", "5", "--json", "sweep.json",
            "--out-dir", "out"]  # fmt: skip
    child = Child(args, tmp_path, child_env, module="tdpo_jax.sweep")
    code, out, waited = stop(child, signal.SIGINT, lambda: child.said("it     10 |"))
    assert code == 128 + signal.SIGINT, out
    assert waited < 15 and "Traceback" not in out
    assert "stopped by SIGINT" in out
    partial = json.loads((tmp_path / "sweep.json").read_text())
    assert partial["interrupted"] == "SIGINT" and partial["lanes"] == 4
    assert partial["total_lanes"] == 4 and partial["lanes_in_other_processes"] == []
    for point in partial["points"]:
        assert point["reported_iterations"][:2] == [5, 10] and len(point["payoffs"]) >= 2
    assert {(p["seed"], p["cg_damping"]) for p in partial["points"]} == {
        (s, d) for s in (0, 1) for d in (0.01, 0.1)
    }
    # --out-dir keeps the same: sweep.json as --json, and every lane's file marked interrupted
    assert json.loads((tmp_path / "out" / "sweep.json").read_text()) == partial
    lanes = tmp_path / "out" / "lanes"
    for point in partial["points"]:
        lane = json.loads((lanes / f"lane-{point['lane']:04d}.json").read_text())
        assert lane["interrupted"] == "SIGINT" and lane["process"] == 0
        assert lane["payoffs"] == point["payoffs"] and lane["seed"] == point["seed"]


@pytest.mark.slow
def test_a_stopped_search_and_comparison_exit_at_once(tmp_path, child_env):
    hpo = ["--env", "pendulum", *SMALL, "--trials", "4", "--batch", "2", "--seeds", "1",
           "--iterations", "1000000", "--out-dir", "o", "--storage", "sqlite:///s.db"]  # fmt: skip
    child = Child(hpo, tmp_path, child_env, module="tdpo_jax.hpo")
    assert wait_for(lambda: child.said("searching"), timeout=300), "".join(child.lines)
    time.sleep(2)  # the first batch is claimed at once, then compiles and trains (for hours)
    code, out, waited = stop(child, signal.SIGTERM, lambda: True)
    assert code == 128 + signal.SIGTERM, out
    assert waited < 15 and "Traceback" not in out
    assert "stopped by SIGTERM" in out and "run the same command again" in out
    # the batch that was training is re-queued on the way out, not left running until its
    # heartbeat goes stale: the same command, run again at once, asks trials 0 and 1 again
    import optuna

    study = optuna.load_study(study_name="tdpo-pendulum", storage=f"sqlite:///{tmp_path}/s.db")
    states = {t.number: t.state.name for t in study.get_trials()}
    assert states == {0: "FAIL", 1: "FAIL", 2: "WAITING", 3: "WAITING"}, (states, out)
    assert "trials cut short, 0, 1, are asked again" in out

    compare = ["--env", "pendulum", "--methods", "tdpo", "--seeds", "1", "--out", "cmp",
               "--env-steps", "1000000000", "--num-evals", "2", "--episodes", "2",
               "--option", "tdpo.num_pairs=4", "--option", "tdpo.horizon=20"]  # fmt: skip
    child = Child(compare, tmp_path, child_env, module="tdpo_jax.compare")
    assert wait_for(lambda: (tmp_path / "cmp").is_dir(), timeout=300)
    time.sleep(2)  # TDPO compiles and trains: one chunk would take hours
    code, out, waited = stop(child, signal.SIGINT, lambda: True)
    assert code == 128 + signal.SIGINT, out
    assert waited < 15 and "Traceback" not in out
    assert "stopped by SIGINT: no run finished" in out


@pytest.mark.slow
def test_a_stopped_group_of_processes_keeps_each_process_lanes(tmp_path, child_env):
    """SIGTERM to both processes of a 2-process sweep (as `scancel` sends it to every task): each
    exits 143 within seconds and writes its own lanes' curves so far."""
    import socket

    with socket.socket() as probe:
        probe.bind(("localhost", 0))
        port = probe.getsockname()[1]
    args = ["--env", "pendulum", *SMALL, "--seeds", "2", "--grid", "cg_damping=0.01,0.1",
            "--iterations", "1000000", "--progress-every", "5", "--out-dir", "out",
            "--coordinator", f"localhost:{port}", "--num-processes", "2"]  # fmt: skip
    group = [Child([*args, "--process-id", str(i)], tmp_path, child_env, module="tdpo_jax.sweep")
             for i in range(2)]  # fmt: skip
    for i, child in enumerate(group):
        assert wait_for(lambda c=child, i=i: c.said(f"process {i}: it     10 |"), timeout=300), (
            "".join(child.lines)
        )
    sent = time.monotonic()
    for child in group:
        child.proc.send_signal(signal.SIGTERM)
    for i, child in enumerate(group):
        code, out = child.finish(timeout=60)
        assert code == 128 + signal.SIGTERM, out
        assert "Traceback" not in out and "stopped by SIGTERM" in out
        other = "2-3" if i == 0 else "0-1"
        assert f"lanes {other} are the other processes' (in their files under out/lanes)" in out
        for lane in (2 * i, 2 * i + 1):  # 4 lanes, blocks of 2 per process
            record = json.loads((tmp_path / "out" / "lanes" / f"lane-{lane:04d}.json").read_text())
            assert record["process"] == i and record["interrupted"] == "SIGTERM"
            assert record["reported_iterations"][:2] == [5, 10]
    assert time.monotonic() - sent < 30
    partial = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert [p["lane"] for p in partial["points"]] == [0, 1]  # process 0 writes its own lanes
    assert partial["total_lanes"] == 4 and partial["lanes_in_other_processes"] == [2, 3]
