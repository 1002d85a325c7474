"""The fused leg physics (envs/leg/fused/) against MJX, per step, on random states.

MJX runs MuJoCo's default solver budget (100 Newton / 50 line-search iterations) with a
tolerance of 1e-14, i.e. converged; the fused physics runs the env's default. Both start from the
same qacc_warmstart (zero for half the states, a random guess for the others: MJX keeps whichever
has the lower cost, so both branches of that choice are exercised). Float64, 1200 states drawn so
that each regime the leg meets appears many times: free flight, one capsule end in contact, both
ends in contact (the shank flat on the ground), contacts sticking (every pyramid edge pushing) and
sliding (an edge slack). The states' joint velocities also put the friction-loss rows in both
their zones. Tolerances from the issue: relative |Δqacc| ≤ 1e-7 and the contact force likewise.
"""

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from tdpo_jax.envs.leg import mjx_physics as physics
from tdpo_jax.envs.leg.config import LegConfig
from tdpo_jax.envs.leg.fused import physics as leg_fused
from tdpo_jax.envs.leg.fused.model import fused_model
from tdpo_jax.envs.leg.fused.solver import Problem, Row, _exact_line_search, total_cost

PER_REGIME = 300
L1 = L2 = 0.14
RADIUS = 0.005


def random_states(seed: int) -> dict[str, np.ndarray]:
    """qpos, qvel, ctrl, qacc_warmstart [n, ·] and the regime each state was drawn for."""
    rng = np.random.default_rng(seed)
    n = PER_REGIME
    qposes, regimes = [], []
    for regime in ("flight", "one", "two", "sticking"):
        hip = rng.uniform(-np.pi, 0.0, n)  # the knee below the hip
        knee = rng.uniform(-2.70, -0.62, n)
        if regime == "two":  # the shank flat on the ground: both ends at one height
            hip = rng.uniform(-1.9, -0.5, n)
            knee = -np.pi - hip + rng.uniform(-0.003, 0.003, n)
        knee_z = L1 * np.sin(hip)
        lowest = np.minimum(knee_z, knee_z + L2 * np.sin(hip + knee))
        depth = {"flight": rng.uniform(0.002, 0.05, n), "one": rng.uniform(-0.003, 0.0, n),
                 "two": rng.uniform(-0.002, -0.0006, n),
                 "sticking": rng.uniform(-0.003, -0.0005, n)}[regime]  # fmt: skip
        qposes.append(np.stack([-lowest + RADIUS + depth, hip, knee], axis=1))
        regimes += [regime] * n
    qpos = np.concatenate(qposes)
    scale = np.where(np.array(regimes)[:, None] == "sticking", 0.01, 1.0)
    qvel = rng.normal(0.0, 1.0, qpos.shape) * np.array([0.5, 4.0, 4.0]) * scale
    ctrl = rng.normal(0.0, 1.5, (len(qpos), 2))
    warm = rng.normal(0.0, 20.0, qpos.shape) * (rng.uniform(size=(len(qpos), 1)) < 0.5)
    return {"qpos": qpos, "qvel": qvel, "ctrl": ctrl, "warm": warm, "regime": np.array(regimes)}


@pytest.fixture(scope="module")
def compared():
    """(states, MJX results, fused results): qacc [n, 3], force_z [n, 2], edge forces, dist."""
    with jax.enable_x64(True):
        config = LegConfig()
        converged = LegConfig(solver_iterations=100, solver_ls_iterations=50,
                              solver_tolerance=1e-14)  # fmt: skip
        sys = mjx.put_model(physics.load_mj_model(converged), impl="jax")
        fm = fused_model(physics.load_mj_model(config))
        data0 = mjx.make_data(sys)

        def oracle(qpos, qvel, ctrl, warm):
            d = data0.replace(qpos=qpos, qvel=qvel, ctrl=ctrl, qacc_warmstart=warm)
            d = mjx.forward(sys, d)
            force = physics.contact_force_z(sys, d, 2)
            return d.qacc, force, d._impl.efc_force[3:], d._impl.contact.dist

        def ours(qpos, qvel, ctrl, warm):
            loop = leg_fused.resolve_loop(config.fused_loop)
            f = leg_fused.forward(fm, qpos, qvel, ctrl, warm, config.fused_iterations, loop)
            return jnp.stack(f.qacc), jnp.stack(f.contact_force_z), jnp.stack(f.contact_dist)

        states = random_states(0)
        args = [jnp.asarray(states[k]) for k in ("qpos", "qvel", "ctrl", "warm")]
        mjx_out = jax.tree.map(np.asarray, jax.jit(jax.vmap(oracle))(*args))
        fused_out = jax.tree.map(np.asarray, jax.jit(jax.vmap(ours))(*args))
        yield states, mjx_out, fused_out


def test_the_random_states_cover_every_regime(compared):
    states, (qacc, force, edges, dist), _ = compared
    in_contact = (dist < 0).sum(axis=1)
    assert np.bincount(in_contact, minlength=3).min() >= 100  # no, one and two ends in contact
    # pyramid edges of an active contact: all pushing = sticking, one slack = sliding
    per_end = edges.reshape(len(edges), 2, 4)
    active = dist < 0
    sticking = active & np.all(per_end > 1e-9, axis=2)
    sliding = active & np.any(per_end <= 1e-9, axis=2)
    assert sticking.sum() >= 100 and sliding.sum() >= 100, (sticking.sum(), sliding.sum())
    assert np.all(np.isfinite(qacc)) and np.all(force >= 0)


def test_qacc_and_contact_force_match_converged_mjx(compared):
    _, (qacc, force, _, dist), (f_qacc, f_force, f_dist) = compared
    np.testing.assert_allclose(f_dist, dist, rtol=0, atol=1e-15)
    rel_qacc = np.linalg.norm(f_qacc - qacc, axis=1) / np.linalg.norm(qacc, axis=1)
    assert rel_qacc.max() <= 1e-7, (rel_qacc.max(), np.argmax(rel_qacc))
    scale = np.maximum(np.abs(force).max(axis=1), 1e-6)
    rel_force = np.abs(f_force - force).max(axis=1) / scale
    assert rel_force.max() <= 1e-7, (rel_force.max(), np.argmax(rel_force))


def test_one_newton_iteration_is_not_enough(x64):
    # the comparison above can fail: a starved fused solver misses converged MJX by far
    states = random_states(1)
    fm = fused_model(physics.load_mj_model(LegConfig()))
    sys = mjx.put_model(physics.load_mj_model(LegConfig(solver_iterations=100,
                        solver_ls_iterations=50, solver_tolerance=1e-14)), impl="jax")  # fmt: skip
    index = np.flatnonzero(states["regime"] == "two")[:50]
    args = [jnp.asarray(states[k][index]) for k in ("qpos", "qvel", "ctrl")]

    def gap(qpos, qvel, ctrl):
        ours = jnp.stack(leg_fused.forward(fm, qpos, qvel, ctrl, jnp.zeros(3), 1).qacc)
        d = mjx.forward(sys, mjx.make_data(sys).replace(qpos=qpos, qvel=qvel, ctrl=ctrl))
        return jnp.linalg.norm(ours - d.qacc) / jnp.linalg.norm(d.qacc)

    assert float(jnp.max(jax.jit(jax.vmap(gap))(*args))) > 1e-3


def test_the_line_search_is_exact(x64):
    # random 3-dof problems with friction-loss and contact rows: the chosen step minimises the
    # cost along the line, to the resolution of a dense grid around it
    rng = np.random.default_rng(2)
    for _ in range(20):
        a = rng.normal(size=(3, 3))
        mass = a @ a.T + 0.1 * np.eye(3)
        upper = tuple(jnp.asarray(mass[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1),
                                                            (1, 2), (2, 2)))  # fmt: skip
        rows = [Row(tuple(jnp.asarray(v) for v in rng.normal(size=3)), jnp.asarray(rng.normal()),
                    jnp.asarray(rng.uniform(0.5, 5)), float(limit))
                for limit in (0.0, 0.0, 0.0, 0.7, 1.3)]  # fmt: skip
        problem = Problem(upper, tuple(jnp.asarray(v) for v in rng.normal(size=3)), rows)
        qacc = tuple(jnp.asarray(v) for v in rng.normal(size=3))
        search = tuple(jnp.asarray(v) for v in rng.normal(size=3))
        xs = [sum(j * q for j, q in zip(r.j, qacc, strict=True)) - r.aref for r in rows]
        alpha = float(_exact_line_search(problem, qacc, search, xs))

        def cost(t, problem=problem, qacc=qacc, search=search):
            moved = tuple(q + t * s for q, s in zip(qacc, search, strict=True))
            return total_cost(problem, moved)

        grid = jnp.linspace(0.0, max(3 * alpha, 1.0), 2001)
        best = float(jnp.min(jax.jit(jax.vmap(cost))(grid)))
        assert float(cost(alpha)) <= best + 1e-12 * (1 + abs(best))


def test_a_model_the_closed_form_does_not_describe_is_refused():
    model = physics.load_mj_model(LegConfig())
    moved = copy.deepcopy(model)
    moved.body_ipos[moved.body("lowerleg").id] = (0.01, -0.016, 0.0)  # COM off the knee axis
    with pytest.raises(ValueError, match="centres of mass on the joint axes"):
        fused_model(moved)
    elliptic = copy.deepcopy(model)
    elliptic.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    with pytest.raises(ValueError, match="pyramidal Newton"):
        fused_model(elliptic)


@pytest.mark.parametrize("loop", ["scan2", "scan3", "while"])
def test_every_newton_loop_runs_the_iterations_it_is_given(x64, loop):
    # cold starts in contact, where each Newton iteration still moves qacc: for every count
    # (odd ones too: a partly unrolled loop's remainder) the loop form equals the written-out
    # iterations, and a count short of convergence differs from the next (so it can fail)
    states = random_states(3)
    index = np.flatnonzero(states["regime"] == "two")[:40]
    fm = fused_model(physics.load_mj_model(LegConfig()))
    args = [jnp.asarray(states[k][index]) for k in ("qpos", "qvel", "ctrl")]

    def qacc(iterations, form):
        def one(qpos, qvel, ctrl):
            f = leg_fused.forward(fm, qpos, qvel, ctrl, jnp.zeros(3), iterations, form)
            return jnp.stack(f.qacc)

        return np.asarray(jax.jit(jax.vmap(one))(*args))

    written_out = [qacc(n, "unrolled") for n in range(1, 6)]
    for n, expected in enumerate(written_out, start=1):
        np.testing.assert_allclose(qacc(n, loop), expected, rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(written_out[0] - written_out[1])) > 1e-3


@pytest.mark.parametrize(
    ("backend", "expected"), [("cpu", "while"), ("gpu", "scan3"), ("tpu", "scan3")]
)
def test_auto_picks_the_early_exit_on_a_cpu_and_three_iterations_a_trip_elsewhere(
    monkeypatch, backend, expected
):
    # BENCHMARKS.md: the early exit is free on a CPU; on a GPU two trips of three iterations beat
    # six trips of one (an iteration 0.885 s against 1.138 s); an explicit loop is kept as given
    monkeypatch.setattr(leg_fused.jax, "default_backend", lambda: backend)
    assert leg_fused.resolve_loop("auto") == expected
    assert leg_fused.resolve_loop("scan") == "scan"
