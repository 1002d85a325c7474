"""`mjx.step` with a fixed number of constraint-solver iterations (LegConfig.solver_loop="fixed").

Why: MJX's `solver.solve` runs its Newton iterations in a `lax.while_loop` that stops once the
cost improvement and gradient fall under `opt.tolerance`. Under vmap the loop runs until every lane
has converged (or the budget is spent), and XLA's GPU runtime ends every iteration of a loop whose
trip count is unknown at compile time with a device-to-host copy of the predicate and a wait for
it: up to 8 host round trips per 4 kHz step at our budget. A loop with a static trip count has no
predicate to read back. (What that saves on a GPU is not measured yet: BENCHMARKS.md.) The
iterate is unchanged: a Newton iteration from a converged
qacc is a no-op up to rounding (the line search keeps qacc unless the cost decreases), so running
the whole budget gives the result of the early-exit loop to within the solver tolerance; the
tests check both against each other and against MuJoCo's C engine.

This is MJX 3.17's own `forward` / `solve` / `euler` (mujoco/mjx/_src/forward.py, solver.py),
composed from its functions; only the solver's `while_loop` is replaced by `fori_loop`. The
private functions it calls are pinned by the `mujoco-mjx` version in pyproject.toml.
"""

from __future__ import annotations

import jax
from mujoco import mjx
from mujoco.mjx._src import forward as mjx_forward
from mujoco.mjx._src import sensor, solver
from mujoco.mjx._src.types import DisableBit, IntegratorType, SolverType


def fixed_iteration_solve(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """`solver.solve` running exactly `m.opt.iterations` Newton iterations (no early exit)."""
    if m.opt.solver != SolverType.NEWTON:
        raise ValueError(
            f"the fixed-iteration solve supports the Newton solver, got {m.opt.solver}"
        )

    def body(_, ctx: solver.Context) -> solver.Context:
        ctx = solver._linesearch(m, d, ctx)
        ctx = solver._update_constraint(m, d, ctx)
        ctx = solver._update_gradient(m, d, ctx)
        return ctx.replace(search=-ctx.Mgrad, solver_niter=ctx.solver_niter + 1)

    qacc = d.qacc_smooth
    if not m.opt.disableflags & DisableBit.WARMSTART:  # as solver.solve: the better start
        warm = solver.Context.create(m, d.replace(qacc=d.qacc_warmstart), grad=False)
        smooth = solver.Context.create(m, d.replace(qacc=d.qacc_smooth), grad=False)
        qacc = jax.numpy.where(warm.cost < smooth.cost, d.qacc_warmstart, d.qacc_smooth)
    d = d.replace(qacc=qacc)
    ctx = jax.lax.fori_loop(0, m.opt.iterations, body, solver.Context.create(m, d))
    return d.tree_replace({
        "qfrc_constraint": ctx.qfrc_constraint,
        "qacc": ctx.qacc,
        "_impl.efc_force": ctx.efc_force,
    })  # fmt: skip


def fixed_iteration_step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """`mjx.step` (JAX implementation, Euler) with `fixed_iteration_solve` as its solver."""
    if m.opt.integrator != IntegratorType.EULER:
        raise ValueError(f"the fixed-iteration step supports the Euler integrator, got "
                         f"{m.opt.integrator}")  # fmt: skip
    d = mjx_forward.fwd_position(m, d)
    d = sensor.sensor_pos(m, d)
    d = mjx_forward.fwd_velocity(m, d)
    d = sensor.sensor_vel(m, d)
    d = mjx_forward.fwd_actuation(m, d)
    d = mjx_forward.fwd_acceleration(m, d)
    if d._impl.efc_J.size == 0:
        d = d.replace(qacc=d.qacc_smooth)
    else:
        d = sensor.sensor_acc(m, fixed_iteration_solve(m, d))
    return mjx_forward.euler(m, d)
