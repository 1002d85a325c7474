"""sharding.py on one device, and the 8-device checks (sharded_checks.py beside this file) in a
subprocess."""

import os
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support.cli import run_module

from tdpo_jax import counter, sharding
from tdpo_jax.config import for_env


def test_padding_copies_the_last_lane_and_drop_padding_undoes_it():
    tree = {
        "keys": jax.random.split(jax.random.PRNGKey(0), 3),
        "steps": jax.vmap(lambda n: counter.add(counter.zero_counter(), n))(jnp.arange(3)),
        "x": jnp.arange(6.0).reshape(3, 2),
    }
    # multiples of the device count, ≥ 2 lanes per device once there are 2 lanes
    assert [sharding.padded_size(n, 4) for n in (1, 2, 4, 5, 8, 9)] == [4, 8, 8, 8, 8, 12]
    assert [sharding.padded_size(n, 1) for n in (1, 2, 3)] == [1, 2, 3]
    padded = sharding.pad_lanes(tree, 8)
    assert sharding.lane_count(padded) == 8
    for full, leaf in zip(jax.tree.leaves(padded), jax.tree.leaves(tree), strict=True):
        np.testing.assert_array_equal(full[:3], leaf)
        np.testing.assert_array_equal(full[3:], np.repeat(leaf[-1:], 5, axis=0))
    for back, leaf in zip(
        jax.tree.leaves(sharding.drop_padding(padded, 3)), jax.tree.leaves(tree), strict=True
    ):
        np.testing.assert_array_equal(back, leaf)
    assert sharding.pad_lanes(tree, 3)["x"] is tree["x"]  # nothing to pad: unchanged


def test_bad_lane_axes_and_device_counts_are_clear_errors():
    with pytest.raises(ValueError, match="same leading lane axis"):
        sharding.lane_count((jnp.zeros(3), jnp.zeros(4)))
    with pytest.raises(ValueError, match="same leading lane axis"):
        sharding.lane_count(jnp.zeros(()))
    local = jax.local_device_count()
    for bad in (0, local + 1):
        with pytest.raises(ValueError, match=rf"devices={bad} .* valid: 1 … {local}"):
            sharding.lane_mesh(bad)
    with pytest.raises(ValueError, match="invalid lane_devices=0"):
        for_env(object(), horizon=10, lane_devices=0)


def test_one_device_is_the_plain_program():
    fn = lambda x: jnp.sin(x) * 2  # noqa: E731
    x = jnp.linspace(0.0, 1.0, 5)
    np.testing.assert_array_equal(sharding.vmap_lanes(fn, 1)(x), jax.vmap(fn)(x))
    mesh = sharding.lane_mesh(1)
    np.testing.assert_array_equal(sharding.run_lanes(jax.vmap(fn), mesh, x), jax.vmap(fn)(x))
    assert sharding.describe_devices(mesh.devices.flat).endswith(" ×1")


def test_sweep_cli_rejects_more_devices_than_there_are():
    run = run_module(
        "tdpo_jax.sweep", "--env", "pendulum", "--iterations", "1", "--devices", "3", timeout=120
    )
    assert run.returncode == 2
    assert "devices=3 but this process has 1 local device(s)" in run.stderr


@pytest.mark.parametrize(
    "main, argv, message",
    [
        ("tdpo_jax.cli.train", ["--env", "pendulum", "--iterations", "1", "--lane-devices", "2"],
         r"devices=2 but this process has 1 local device\(s\)"),
        ("tdpo_jax.cli.hpo", ["--env", "pendulum", "--trials", "1", "--devices", "2"],
         r"devices=2 but this process has 1 local device\(s\)"),
        ("tdpo_jax.cli.bench", ["--envs", "pendulum", "--sections", "sweep", "--devices", "1", "2"],
         r"--devices \[1, 2\]: valid counts are 1 … 1 \(local\)"),
    ],
)  # fmt: skip
def test_train_hpo_and_bench_refuse_more_devices_than_there_are(main, argv, message, tmp_path,
                                                                 monkeypatch, capsys):  # fmt: skip
    import importlib

    monkeypatch.chdir(tmp_path)  # nothing may be written, but if it were: not into the repo
    with pytest.raises(SystemExit) as exit_:
        importlib.import_module(main).main(argv)
    assert exit_.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    assert not any(tmp_path.rglob("*.json"))  # refused before a run dir or study was written


@pytest.mark.slow
def test_on_eight_forced_host_devices():
    """Sharded sweeps, HPO batches, split lanes of one run and the bench's device rows on 8 CPU
    devices (XLA_FLAGS must be set before jax is imported: its own pytest process)."""
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=8"
    env = {**os.environ, "XLA_FLAGS": flags.strip()}  # flags this process was given kept
    checks = Path(__file__).parent / "sharded_checks.py"
    run = run_module("pytest", "-q", "-p", "no:cacheprovider", str(checks), env=env, timeout=900)
    assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-3000:]
    assert "5 passed" in run.stdout
