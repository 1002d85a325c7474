"""experiments/e8_split.py: the E8 split of a compare run's wall time (issue 17 item 5)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import pytest
from support.scripts import load_experiment


@pytest.fixture(scope="module")
def e8():
    return load_experiment("e8_split.py")


def record(method: str, seed: int, **overrides) -> dict:
    """A compare record as `python -m tdpo_jax.compare` writes it (the fields the split reads)."""
    base = {
        "env": "pendulum", "env_options": None, "device": jax.devices()[0].device_kind,
        "method": method, "seed": seed, "env_steps": 100_000, "wall_time_s": 10.0,
        "curve_wall_s": [1.0, 5.0, 10.0], "seeds_in_batch": 1,
        "scoring": {"episodes": 4, "horizon": 200},
        "settings": {"num_envs": 16},
    }  # fmt: skip
    return base | overrides


def write(directory: Path, records: list[dict]) -> Path:
    directory.mkdir()
    for r in records:
        (directory / f"{r['method']}_seed{r['seed']}.json").write_text(json.dumps(r))
    return directory


def test_lanes_count_tdpo_rollouts_and_the_seeds_vmapped_together(e8):
    tdpo = {"method": "tdpo", "seeds_in_batch": 8,
            "settings": {"num_pairs": 128, "branches_per_base": 1}}  # fmt: skip
    assert e8.lanes_of(tdpo) == 2048  # 128 perturbed + 128 base, 8 seeds
    shared = {**tdpo, "settings": {"num_pairs": 128, "branches_per_base": 4}}
    assert e8.lanes_of(shared) == 160 * 8
    sb3 = {"method": "trpo", "seeds_in_batch": 1, "settings": {"n_envs": 64}}
    assert e8.lanes_of(sb3) == 64


def test_the_split_adds_up_to_the_wall_time_and_sums_sequential_seeds(e8, tmp_path):
    args = e8.Args(dirs=(), steps=20, repeats=2)
    runs = write(tmp_path / "runs", [record("ppo", 0), record("ppo", 1, wall_time_s=30.0)])
    (row,) = e8.split(runs, args)
    assert row["wall_s"] == 40.0  # one seed after another: the walls add
    assert row["pairs"] == 200_000 and row["lanes"] == 16
    assert row["s_per_M"] == pytest.approx(200.0)
    assert row["simulation_s_per_M"] > 0 and row["scoring_s_per_M"] > 0
    parts = row["simulation_s_per_M"] + row["scoring_s_per_M"] + row["rest_s_per_M"]
    assert parts == pytest.approx(row["s_per_M"])
    # vmapped seeds ran together: the longest wall is the run's, not the sum
    vmapped = [record("td3", s, seeds_in_batch=2, wall_time_s=10.0 + s) for s in (0, 1)]
    (row,) = e8.split(write(tmp_path / "vmapped", vmapped), args)
    assert row["wall_s"] == 11.0 and row["lanes"] == 32


def test_runs_from_another_device_are_skipped_not_split(e8, tmp_path, capsys):
    runs = write(tmp_path / "gpu", [record("ppo", 0, device="NVIDIA H100 80GB HBM3")])
    assert e8.split(runs, e8.Args(dirs=())) == []
    assert "NVIDIA H100" in capsys.readouterr().out
