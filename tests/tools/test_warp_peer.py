"""The bench's MuJoCo Warp peer (tdpo_jax.bench.warp_peer): Warp steps the leg's model as MuJoCo's
C engine does, and the bench's raw section gives it rows where the setting runs the MuJoCo model.

Warp runs on its CPU device here (slowly: its GPU path is what the bench times on a card).
Tolerance: float32 against the C engine's float64 through the 0.45 m drop and the ground impact
(first contact at step ≈810): measured 1.1e-5 in qpos and 6.7e-4 in qvel over 1600 steps.
"""

import numpy as np
import pytest
from support.leg_c_engine import (
    DROP_QPOS,
    c_engine_reference,
    c_engine_trajectory,
    drop_torques,
    warp_trajectory,
)

from tdpo_jax import envs
from tdpo_jax.bench import BenchSettings, format_tables, run_bench, validate_settings, warp_peer

pytest.importorskip("mujoco_warp", reason="the [warp] extra is part of [test]")
STEPS = 1200
QPOS_TOL, QVEL_TOL = 1e-4, 5e-3


def deviation(model) -> tuple[float, float, int]:
    """Max |Δqpos|, |Δqvel| of Warp against the converged C engine, and the contact steps."""
    ctrls = drop_torques(STEPS, model.opt.timestep)
    qpos, qvel = np.array(DROP_QPOS), np.zeros(3)
    c_qpos, c_qvel, ncon = c_engine_trajectory(c_engine_reference(model), qpos, qvel, ctrls)
    w_qpos, w_qvel = warp_trajectory(model, qpos, qvel, ctrls)
    return np.max(np.abs(w_qpos - c_qpos)), np.max(np.abs(w_qvel - c_qvel)), int(np.sum(ncon > 0))


def test_warp_steps_the_leg_as_the_c_engine_through_the_impact():
    dqpos, dqvel, contact_steps = deviation(c_engine_reference(envs.make("leg").mj_model))
    assert contact_steps > 100  # the impact is in the compared stretch
    assert dqpos < QPOS_TOL and dqvel < QVEL_TOL, (dqpos, dqvel)


def test_a_starved_warp_solver_is_caught_by_the_tolerance():
    model = c_engine_reference(envs.make("leg").mj_model)
    model.opt.iterations, model.opt.ls_iterations = 1, 1
    dqpos, dqvel, _ = deviation(model)
    assert dqpos > 10 * QPOS_TOL or dqvel > 10 * QVEL_TOL, (dqpos, dqvel)


def test_the_bench_gives_warp_rows_only_where_the_mujoco_model_runs():
    settings = BenchSettings(
        envs=("leg",), lanes=(2,), raw_steps=3, raw_settle_steps=2, num_pairs=2, horizon=16,
        repeats=1, sections=("raw",), solvers=("mjx", "fused"), rollouts=("warp",),
    )  # fmt: skip
    result = run_bench(settings, log=lambda _: None)
    rows = result["raw"]
    assert result["rollouts"] == ["warp"]
    assert {(r["solver"], r["rollout"]) for r in rows} == {("mjx", "warp")}
    # the asked lanes and TDPO's sampling lanes (2N = 4 for 2 pairs)
    assert sorted(r["lanes"] for r in rows) == [2, 4]
    for row in rows:
        assert row["physics_only"] and row["warp_device"] == "cpu"
        assert row["physics_steps_per_env_step"] == 1  # the 4 kHz leg: one physics step
        assert row["step_latency_us"] > 0 and np.isfinite(row["env_steps_per_s"])
    assert "MuJoCo Warp, the physics alone" in format_tables(result)


def test_warp_row_steps_the_physics_of_every_inner_step():
    row = warp_peer.raw_warp("leg_100hz", {}, lanes=2, steps=1, repeats=1)
    config = envs.make("leg_100hz").config
    assert row["physics_steps_per_env_step"] == config.inner_per_outer * config.physics_per_inner
    assert row["physics_steps_per_env_step"] == 40  # 4 kHz inner steps per 100 Hz action


def test_asking_for_warp_without_it_names_the_extra(monkeypatch):
    monkeypatch.setattr(warp_peer, "available", lambda: False)
    with pytest.raises(ValueError, match=r"--rollouts warp needs MuJoCo Warp: pip install"):
        validate_settings(BenchSettings(envs=("leg",), rollouts=("scan", "warp")))
    with pytest.raises(ValueError, match=r"--rollouts takes scan, kernel, warp, got \['jit'\]"):
        validate_settings(BenchSettings(envs=("leg",), rollouts=("jit",)))


def test_the_default_rollouts_add_warp_only_on_a_gpu():
    from tdpo_jax.bench import rollouts_of

    assert rollouts_of(BenchSettings()) == ("scan", "kernel")  # this CPU
    assert rollouts_of(BenchSettings(rollouts=("warp",))) == ("warp",)
    with pytest.raises(ValueError, match="env 'pendulum' has no MuJoCo model"):
        warp_peer.raw_warp("pendulum", {}, lanes=2, steps=1, repeats=1)
