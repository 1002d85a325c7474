"""`python -m tdpo_jax.bench` end to end on CPU at toy sizes."""

import json
import math

import pytest
from support.cli import run_module

from tdpo_jax.bench import BenchSettings, format_tables, run_bench, solver_settings


@pytest.fixture(scope="module")
def result():
    settings = BenchSettings(
        envs=("pendulum_nlr_v1",),
        lanes=(4,),
        raw_steps=10,
        raw_settle_steps=3,
        num_pairs=4,
        horizon=20,
        seeds=2,
        repeats=1,
        ppo_lanes=8,
    )
    return run_bench(settings, log=lambda _: None)


def test_bench_measures_every_section(result):
    assert result["device"].startswith("cpu")
    assert {r["lanes"] for r in result["raw"]} == {4, 8}  # the asked lanes and 2N
    for row in result["raw"]:
        assert row["env_steps_per_s"] > 0 and row["step_latency_us"] > 0
    # the NLR pendulum has a lane model: scan and kernel side by side in raw and tdpo
    assert {(r["rollout"], r["lanes"]) for r in result["raw"]} == {
        (rollout, lanes) for rollout in ("scan", "kernel") for lanes in (4, 8)
    }
    assert [r["rollout"] for r in result["tdpo"]] == ["scan", "kernel"]
    for tdpo in result["tdpo"]:
        phases = [tdpo[k] for k in ("sampling_s", "surrogate_cg_s", "line_search_s", "explorer_s")]
        assert all(t > 0 for t in phases)
        assert tdpo["env_steps_per_iteration"] == (2 * 4 + 9 * 24) * 20
        ceiling = next(
            r
            for r in result["raw"]
            if (r["lanes"], r["rollout"]) == (tdpo["sampling_lanes"], tdpo["rollout"])
        )
        assert tdpo["ratio_to_raw"] == pytest.approx(
            tdpo["train_env_steps_per_s"] / ceiling["env_steps_per_s"]
        )
    assert [r["seeds"] for r in result["sweep"]] == [1, 2]
    for r in result["sweep"]:  # the paper's 500M env steps at the measured rate, compile included
        assert r["minutes_for_paper_budget"] * 60 > 5e8 / r["train_env_steps_per_s"]
    assert result["ppo"][0]["env_steps_per_s"] > 0
    assert "Brax PPO" in format_tables(result)
    json.dumps(result)  # JSON-ready


def test_bench_cli_rejects_bad_input():
    run = run_module("tdpo_jax.bench", "--envs", "nope", "--lanes", "0", timeout=120)
    assert run.returncode == 2
    assert "unknown env(s) ['nope']" in run.stderr and "'lanes': 0" in run.stderr


def test_solver_settings_keep_mujocos_loop_for_default():
    # an override like solver_loop=fixed applies to 'mjx'; 'default' stays MuJoCo's own solver
    settings = solver_settings("leg", ("default", "mjx", "fused"), {"solver_loop": "fixed"})
    assert settings["mjx"] == {"solver_loop": "fixed", "physics": "mjx"}
    assert settings["default"]["solver_loop"] == "while"
    assert settings["default"]["solver_iterations"] == 100
    assert settings["default"]["physics"] == "mjx"
    assert settings["fused"]["physics"] == "fused"
    assert solver_settings("pendulum_nlr_v1", ("default", "mjx")) == {"n/a": {}}
    with pytest.raises(ValueError, match=r"unknown solver setting\(s\) \['ours'\]"):
        solver_settings("leg", ("ours",))


def test_bench_cli_rejects_a_bad_env_option():
    run = run_module(
        "tdpo_jax.bench", "--envs", "leg", "--env-option", "solver_loop=fast", timeout=120
    )
    assert run.returncode == 2
    assert "solver_loop must be 'while' or 'fixed', got 'fast'" in run.stderr


def test_bench_runs_only_the_sections_asked_in_their_order():
    logged = []
    settings = BenchSettings(
        envs=("pendulum_nlr_v1",), lanes=(4,), raw_steps=5, num_pairs=4, horizon=10, seeds=1,
        repeats=1, sections=("tdpo", "raw"), rollouts=("scan",),
    )  # fmt: skip
    result = run_bench(settings, log=logged.append)
    assert [line.split()[0] for line in logged] == ["tdpo", "raw", "raw"]
    assert result["sweep"] == [] and result["ppo"] == []
    # raw ran after tdpo, so the ratio has no ceiling to divide by yet: NaN, not a wrong number
    assert math.isnan(result["tdpo"][0]["ratio_to_raw"])
