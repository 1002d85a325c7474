"""Checks on 8 forced host devices, run by test_sharding.py as its own pytest process.

XLA_FLAGS=--xla_force_host_platform_device_count=8 must be set before jax is imported, so these
never run in the main test process (the file name keeps pytest from collecting it there).
"""

import dataclasses

import jax
import numpy as np
import pytest
from jax.sharding import PartitionSpec

from tdpo_jax import envs, sharding, sweep
from tdpo_jax.bench import BenchSettings, format_tables, run_bench
from tdpo_jax.config import for_env
from tdpo_jax.hpo import Lanes, SearchSettings
from tdpo_jax.train import fit, make_train

TINY = dict(horizon=10, num_pairs=4, window=2, line_search_states=3, line_search_num_coefs=3,
            hidden_sizes=(16, 16))  # fmt: skip


@pytest.fixture(autouse=True)
def eight_devices():
    assert jax.local_device_count() == 8, "run with --xla_force_host_platform_device_count=8"


def test_sharded_sweep_equals_the_single_device_sweep_bit_for_bit(monkeypatch):
    """6 lanes (2 settings × 3 seeds) on 8 devices: padded to 16, blocks of 2 lanes. Every leaf of
    the final states and metrics that run_sweep's program returns is compared with the plain
    one-device program. The sweep reports progress (as the CLI does by default): each reported
    iteration brings the 6 lanes' payoffs once and nothing from the 10 padding copies."""
    env = envs.make("pendulum")
    grid, seeds = {"cg_damping": [0.1, 2.0]}, [0, 1, 2]
    config, base = for_env(env, **TINY)
    keys, hparams = sweep.stack_lanes(sweep.grid_points(grid, seeds), base)
    train = jax.vmap(make_train(env, config, 2))
    single = jax.device_get(jax.jit(train)(keys, hparams))  # the sweep before sharding
    returned, heard = [], {}

    def recording_run_lanes(*args, **options):
        returned.append(jax.device_get(run_lanes(*args, **options)))
        return returned[-1]

    def progress(env_steps, metrics):
        payoffs = heard.setdefault(int(metrics["train/iteration"]), [])
        payoffs.append(metrics["train/normalized_payoff"])

    run_lanes = sharding.run_lanes
    monkeypatch.setattr(sharding, "run_lanes", recording_run_lanes)
    result = sweep.run_sweep(env, grid, seeds=seeds, iterations=2, devices=8,
                             progress_fn=progress, progress_every=1, **TINY)  # fmt: skip
    (sharded,) = returned
    paths = jax.tree_util.tree_leaves_with_path(single)
    for (path, expected), actual in zip(paths, jax.tree.leaves(sharded), strict=True):
        np.testing.assert_array_equal(actual, expected, err_msg=jax.tree_util.keystr(path))
    curves = np.asarray(result["payoff_curves"])  # [6 lanes, 2 iterations]
    np.testing.assert_array_equal(curves, single[1].normalized_payoff)
    assert len(np.unique(curves[:, -1])) == 6  # every lane trained differently
    assert not np.array_equal(curves[:, 0], curves[:, -1])  # and the policies moved
    assert result["device"] == "cpu:cpu ×8"
    assert sorted(heard) == [1, 2]
    for iteration, payoffs in heard.items():  # the callback's float32 → Python float: exact
        np.testing.assert_array_equal(sorted(payoffs), sorted(curves[:, iteration - 1]))


def test_the_sharded_program_places_the_lanes_on_every_device():
    env = envs.make("pendulum")
    batched = jax.vmap(lambda key: env.reset(key).obs)
    keys = jax.random.split(jax.random.PRNGKey(0), 5)
    mesh = sharding.lane_mesh()
    padded = sharding.pad_lanes(keys, sharding.padded_size(5, mesh.size))  # 16: 2 per device
    out = sharding.shard_lanes(batched, mesh)(padded)
    assert out.sharding.spec == PartitionSpec(sharding.LANE_AXIS)
    shards = out.addressable_shards
    assert {shard.device for shard in shards} == set(jax.local_devices())
    expected = np.asarray(batched(padded))
    for shard in shards:  # device i holds lanes 2i, 2i + 1; lanes 5-15 are copies of lane 4
        assert shard.data.shape == (2, *expected.shape[1:])
        np.testing.assert_array_equal(np.asarray(shard.data), expected[shard.index])
    np.testing.assert_array_equal(expected[5:], np.repeat(expected[4:5], 11, axis=0))
    dropped = sharding.run_lanes(batched, mesh, keys)
    np.testing.assert_array_equal(np.asarray(dropped), expected[:5])
    # vmap_lanes (one run's lanes) inside a jitted program: outputs split over the 8 devices
    inner = jax.jit(sharding.vmap_lanes(lambda key: env.reset(key).obs, 8))(padded)
    assert {shard.device for shard in inner.addressable_shards} == set(jax.local_devices())
    assert all(shard.data.shape[0] == 2 for shard in inner.addressable_shards)
    np.testing.assert_array_equal(np.asarray(inner), expected)


def test_split_lanes_of_one_run_equal_the_unsplit_run(x64):
    """24 DeVine rollouts (3 per device) and 5 line-search states (padded to 8): the advantages,
    the surrogate gradient, the Wasserstein products (CG, w2) and the search agree."""
    env = envs.make("pendulum")
    settings = {**TINY, "num_pairs": 12, "line_search_states": 5, "cg_damping": 2.0}
    runs = {}
    for devices in (1, 8):
        config, hparams = for_env(env, **settings, lane_devices=devices)
        runs[devices] = fit(config=config, env=env, hparams=hparams, key=jax.random.PRNGKey(0),
                            num_iterations=2, chunk_size=2, log=lambda _: None)  # fmt: skip
    (state_1, rows_1), (state_8, rows_8) = runs[1], runs[8]
    names = ["normalized_payoff", "advantage_mean", "advantage_std", "gradient_norm",
             "cg_residual_sq_final", "max_step_scale", "w2", "predicted_gain",
             "line_search_gain", "exploration_std"]  # fmt: skip
    for row_1, row_8 in zip(rows_1, rows_8, strict=True):
        for name in names:
            np.testing.assert_allclose(row_8[name], row_1[name], rtol=1e-10, err_msg=name)
        assert row_8["line_search_coef"] == row_1["line_search_coef"]
        assert row_8["cg_iterations"] == row_1["cg_iterations"]
    assert any(row["step_scale"] > 0 for row in rows_1)  # the policy moved
    for a, b in zip(jax.tree.leaves(state_8.params), jax.tree.leaves(state_1.params), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)


def test_hpo_batch_on_eight_devices_equals_one_device():
    """3 proposals × 1 seed on 8 devices: padded to 16 (one-lane blocks would compile to other
    arithmetic: sharding.padded_size)."""
    env = envs.make("pendulum")
    search = SearchSettings(
        env="pendulum", env_options={}, iterations=1, seeds=1, objective="final", last_k=1,
        eval_episodes=2, eval_seed=0, eval_discount=None, fixed=TINY, space=(), x64=False,
    )  # fmt: skip
    config, base = for_env(env, **TINY)
    proposals = [{}, {"cg_damping": 0.5}, {"wasserstein_coef": 1.0}]
    results = {}
    for devices in (1, 8):
        lanes = Lanes(env, dataclasses.replace(search, devices=devices))
        results[devices] = lanes.run(config, proposals, base)
    for name, values in results[1].items():
        np.testing.assert_array_equal(results[8][name], values, err_msg=name)
    assert len(np.unique(results[8]["seed_objectives"])) == 3


def test_bench_measures_the_sweep_on_one_and_eight_devices():
    # seeds=1: one seed per device, and no separate seeds-vs-one-seed sweep rows
    settings = BenchSettings(envs=("pendulum",), num_pairs=4, horizon=10, seeds=1, repeats=1,
                             sections=("sweep",), devices=(8,))  # fmt: skip
    result = run_bench(settings, log=lambda _: None)
    rows = result["devices"]
    assert [(r["kind"], r["devices"]) for r in rows] == [
        ("sweep", 1),
        ("sweep", 8),
        ("one run", 1),
        ("one run", 8),
    ]
    sweep_1, sweep_8, run_1, run_8 = rows
    assert (sweep_1["lanes"], sweep_8["lanes"]) == (1, 8)  # seeds per device fixed
    assert result["sweep"] == []
    assert sweep_8["scaling_efficiency"] == pytest.approx(
        sweep_8["train_env_steps_per_s"] / (8 * sweep_1["train_env_steps_per_s"])
    )
    assert run_8["speedup_over_one_device"] == pytest.approx(
        run_1["iteration_s"] / run_8["iteration_s"]
    )
    assert sweep_1["scaling_efficiency"] == run_1["scaling_efficiency"] == 1.0
    assert all(r["iteration_s"] > 0 and r["compile_s"] > 0 for r in rows)
    assert sweep_8["same_bits_as_one_device"] is True  # blocks of 1 seed on 1 and on 8 devices
    assert run_1["params_max_abs_diff"] == 0.0 and 0.0 <= run_8["params_max_abs_diff"] < 1e-4
    assert result["local_devices"] == "cpu:cpu ×8"
    assert "one run" in format_tables(result)
