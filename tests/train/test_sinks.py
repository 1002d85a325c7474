"""Metrics as data: progress_fn and its grouped names, the JSONL / TensorBoard / W&B sinks, and
progress from inside a jitted, vmapped make_train."""

import json
import struct
import sys
import types

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support.settings import SMALL
from support.toy_envs import SmoothOscillator

from tdpo_jax.config import for_env
from tdpo_jax.iteration import IterationMetrics, steps_per_iteration
from tdpo_jax.train import fit, make_train, sinks


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    env = SmoothOscillator(horizon=10, fixed_init=False)
    config, hparams = for_env(env, **SMALL)
    calls = []
    path = tmp_path_factory.mktemp("fit") / "metrics.jsonl"
    state, rows = fit(env, config, hparams, jax.random.PRNGKey(0), 4, chunk_size=2,
                      metrics_path=path, progress_fn=lambda s, m: calls.append((s, m)))  # fmt: skip
    return env, config, hparams, rows, calls, path


def test_progress_fn_gets_every_iteration_under_grouped_names(trained):
    env, config, _, rows, calls, _ = trained
    assert [int(m["train/iteration"]) for _, m in calls] == [1, 2, 3, 4]
    per_iteration = steps_per_iteration(config, env.action_size)
    assert [s for s, _ in calls] == [i * per_iteration for i in (1, 2, 3, 4)]
    assert [m["time/chunk_end"] for _, m in calls] == [0.0, 1.0, 0.0, 1.0]
    names = set(calls[0][1])
    for group in ("train/", "cg/", "line_search/", "explore/", "time/"):
        assert any(n.startswith(group) for n in names), group
    assert {"cg/iterations", "line_search/coef", "explore/std_0", "explore/std_1",
            "train/rejected", "time/env_steps_per_s"} <= names  # fmt: skip
    assert all(isinstance(v, float) for v in calls[0][1].values())
    assert calls[2][1]["train/normalized_payoff"] == rows[2]["normalized_payoff"]


def test_flat_rows_and_metrics_jsonl_keep_their_names(trained):
    _, _, _, rows, calls, path = trained
    names = [f for f in IterationMetrics._fields if f not in ("env_steps", "counted_steps")]
    for key in ("iteration", *names, "env_steps", "counted_steps", "wall_time_s"):
        assert key in rows[0], key
    assert isinstance(rows[0]["cg_converged"], bool) and isinstance(rows[0]["iteration"], int)
    written = [json.loads(line) for line in path.read_text().splitlines()]
    assert written == rows  # the JSONL sink writes exactly the rows fit returns
    assert [sinks.flat(m) for _, m in calls] == rows  # grouped → flat is the inverse


def test_jsonl_sink_never_leaves_half_a_line(tmp_path, monkeypatch):
    path = tmp_path / "m.jsonl"
    sink = sinks.JsonlSink(path)
    sink.append([{"iteration": 1, "normalized_payoff": -1.0}])
    before = path.read_bytes()

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(sinks.jsonl.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left on device"):
        sink.append([{"iteration": 2, "normalized_payoff": -0.5}])
    assert path.read_bytes() == before and sink.offset == len(before)


def read_events(logdir):
    """(tag, step, value) of every scalar in a TensorBoard event directory."""
    from tensorboardX.proto import event_pb2

    scalars = []
    for path in sorted(logdir.glob("events.out.tfevents.*")):
        data, i = path.read_bytes(), 0
        while i < len(data):
            (length,) = struct.unpack("<Q", data[i : i + 8])
            event = event_pb2.Event.FromString(data[i + 12 : i + 12 + length])
            i += 12 + length + 4
            scalars += [(v.tag, event.step, v.simple_value) for v in event.summary.value]
    return scalars


def test_tensorboard_sink_writes_every_scalar_against_env_steps(trained, tmp_path):
    _, _, _, _, calls, _ = trained
    sink = sinks.TensorBoardSink(tmp_path / "tb")
    for steps, metrics in calls:
        sink(steps, metrics)
    sink.close()
    scalars = read_events(tmp_path / "tb")
    payoff = [(s, v) for tag, s, v in scalars if tag == "train/normalized_payoff"]
    assert payoff == [(s, pytest.approx(m["train/normalized_payoff"])) for s, m in calls]
    assert {tag for tag, _, _ in scalars} >= {"cg/residual_sq_final", "explore/std_1"}


def test_wandb_sink_uses_the_module_only_when_asked(monkeypatch, tmp_path):
    logged, inits = [], []
    run = types.SimpleNamespace(log=lambda m, step: logged.append((step, m)), finish=lambda: None)
    fake = types.SimpleNamespace(init=lambda **kw: inits.append(kw) or run)
    monkeypatch.setitem(sys.modules, "wandb", fake)
    sink = sinks.WandbSink(tmp_path, {"env": "pendulum"}, run_id="abc")
    sink(520, {"train/normalized_payoff": -1.0, "time/chunk_end": 1.0})
    sink.close()
    assert inits[0]["id"] == "abc" and inits[0]["resume"] == "allow"
    assert inits[0]["config"] == {"env": "pendulum"}
    assert logged == [(520, {"train/normalized_payoff": -1.0})]
    monkeypatch.setitem(sys.modules, "wandb", None)  # not installed
    with pytest.raises(ValueError, match="pip install wandb"):
        sinks.WandbSink(tmp_path, {}, run_id="abc")


def test_make_train_reports_from_inside_jit_and_vmap_without_changing_numbers(trained):
    env, config, hparams, _, _, _ = trained
    calls = []
    quiet = make_train(env, config, 4)
    loud = make_train(env, config, 4, progress_fn=lambda s, m: calls.append((s, m)),
                      progress_every=2)  # fmt: skip
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    batch = jax.tree.map(lambda h: jnp.full((2,), h, jnp.float32), hparams)
    state_q, metrics_q = jax.jit(jax.vmap(quiet))(keys, batch)
    state_l, metrics_l = jax.jit(jax.vmap(loud))(keys, batch)
    jax.effects_barrier()
    chex.assert_trees_all_equal((state_q, metrics_q), (state_l, metrics_l))
    assert sorted(int(m["train/iteration"]) for _, m in calls) == [2, 2, 4, 4]  # per lane
    reported = sorted(m["train/normalized_payoff"] for _, m in calls if m["train/iteration"] == 4)
    assert reported == pytest.approx(sorted(np.asarray(metrics_q.normalized_payoff[:, 3])))


def test_log_targets_are_checked():
    assert sinks.parse_log_targets("tensorboard,wandb") == ("tensorboard", "wandb")
    assert sinks.parse_log_targets("none") == ()
    with pytest.raises(ValueError, match="unknown target.*'tensorbord'"):
        sinks.parse_log_targets("tensorbord")


class Recording:
    """A sink that keeps what it is given."""

    def __init__(self):
        self.calls, self.closed = [], False

    def __call__(self, env_steps, metrics):
        self.calls.append(env_steps)

    def close(self):
        self.closed = True


def test_a_guarded_sink_that_fails_stalls_or_cannot_open_is_dropped_with_one_warning():
    import threading
    import time

    warnings = []
    ok = Recording()
    guarded = sinks.GuardedSink("ok", lambda: ok, 5.0, warnings.append)
    for step in (1, 2, 3):
        guarded(step, {"time/chunk_end": 1.0})
    guarded.close()
    assert ok.calls == [1, 2, 3] and ok.closed and warnings == []

    class FullDisk(Recording):
        def __call__(self, env_steps, metrics):
            raise OSError(27, "File too large")

    release = threading.Event()

    class Stalled(Recording):
        def __call__(self, env_steps, metrics):
            release.wait()  # a disk or a server that does not answer

    def cannot_open():
        raise OSError(13, "Permission denied", "tb/events")

    for name, open_sink in (("full", FullDisk), ("stalled", Stalled), ("closed", cannot_open)):
        guarded = sinks.GuardedSink(name, open_sink, 0.2, warnings.append)
        start = time.monotonic()
        guarded(1, {})
        time.sleep(0.3)
        guarded(2, {})  # sees the failure or the stall: dropped, returns at once
        guarded(3, {})
        guarded.close()
        assert time.monotonic() - start < 2
    release.set()
    assert warnings == [
        "warning: the full sink is dropped (it failed: File too large); training goes on and "
        "metrics.jsonl keeps every row",
        "warning: the stalled sink is dropped (it has not returned for 0.2 s); training goes on "
        "and metrics.jsonl keeps every row",
        "warning: the closed sink is dropped (it failed: Permission denied: tb/events); training "
        "goes on and metrics.jsonl keeps every row",
    ]
    failing = sinks.SinkSet([FullDisk(), ok], warnings.append)
    failing(4, {})
    failing(5, {})
    assert ok.calls[-2:] == [4, 5] and "FullDisk sink is dropped" in warnings[-1]


def test_a_run_goes_on_when_tensorboard_hits_a_full_disk_and_another_sink_stalls(
    tmp_path, monkeypatch, capsys
):
    import threading

    from tdpo_jax.train import run
    from tdpo_jax.train.options import RunOptions
    from tdpo_jax.train.sinks import registry

    writes = []
    original = sinks.TensorBoardSink.__call__

    def full_after_two(self, env_steps, metrics):
        writes.append(env_steps)
        if len(writes) > 2:
            raise OSError(27, "File too large")
        original(self, env_steps, metrics)

    release = threading.Event()

    class Stalled(Recording):
        def __call__(self, env_steps, metrics):
            release.wait()

    monkeypatch.setattr(sinks.TensorBoardSink, "__call__", full_after_two)
    stalled = registry.Registration("stalled", "a test sink", lambda context: Stalled(), None)
    monkeypatch.setitem(registry._REGISTRY, "stalled", stalled)
    # The summary is built from the rows in memory: a new run never reads metrics.jsonl back.
    monkeypatch.setattr(run, "read_rows", lambda path: pytest.fail("read metrics.jsonl back"))
    env = SmoothOscillator(horizon=10, fixed_init=False)
    config, hparams = for_env(env, **SMALL)
    options = RunOptions(chunk_size=2, log=("tensorboard", "stalled"), sink_timeout_s=0.5)
    _, summary = run.run_training(
        env, config, hparams, seed=0, env_name="oscillator", num_iterations=6,
        run_dir=tmp_path / "run", options=options,
    )  # fmt: skip
    release.set()
    err = capsys.readouterr().err
    assert "warning: the tensorboard sink is dropped (it failed: File too large)" in err
    assert "warning: the stalled sink is dropped" in err
    assert summary["iterations"] == 6 and summary["initial_normalized_payoff"] is not None
    lines = (tmp_path / "run/metrics.jsonl").read_text().splitlines()
    assert [json.loads(line)["iteration"] for line in lines] == list(range(1, 7))
    assert (tmp_path / "run/policy.npz").exists()


def test_the_registry_names_every_sink_and_takes_new_ones(monkeypatch):
    from tdpo_jax.train.sinks import registry

    assert {"tensorboard", "wandb"} <= set(sinks.registered())

    @sinks.register("csv_test", "a sink a test registers")
    def open_csv(context):
        return Recording()

    try:
        assert sinks.parse_log_targets("tensorboard,csv_test") == ("tensorboard", "csv_test")
        with pytest.raises(ValueError, match="valid: csv_test, tensorboard, wandb"):
            sinks.parse_log_targets("nope")
    finally:
        del registry._REGISTRY["csv_test"]
