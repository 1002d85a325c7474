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
    sink(1, {"train/iteration": 1.0, "train/normalized_payoff": -1.0})
    before = path.read_bytes()

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(sinks.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left on device"):
        sink(2, {"train/iteration": 2.0, "train/normalized_payoff": -0.5})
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
