"""MuJoCo's constraint problem for the fused leg, as per-lane scalar code: rows, costs, Newton.

The problem (MJX `solver.solve`, MuJoCo's primal Newton solver) is
    min_a ½(a − a₀)ᵀM(a − a₀) + Σ_r cost_r(J_r·a − aref_r),   a ∈ R³ (qacc), a₀ = qacc_smooth,
strictly convex and piecewise quadratic, so its minimiser is unique and any converged method gives
MJX's answer. Each Newton iteration takes the direction −H⁻¹∇ (H = M + Σ D·JJᵀ over the rows in
their quadratic zone; a 3×3 Cholesky written out) and minimises exactly along it: the cost's
derivative along the line is piecewise linear and nondecreasing, with a kink where a row changes
zone (one per contact edge, two per friction-loss row). Evaluating it at every kink brackets its
root between two neighbouring kinks, where it is linear, so the step is exact with no inner loop.
(MuJoCo's own line search iterates a bracketed 1-D Newton instead; a full Newton step with no
line search cycles on this problem: measured on 2000 random contact states.) At the optimum an
iteration is a no-op: zero gradient, zero direction.

Everything is written on scalars: a 3-vector is a tuple of 3 arrays of the lane shape, a
symmetric 3×3 a tuple of 6 (m00, m01, m02, m11, m12, m22); no small dots or linalg calls, which
XLA would launch as separate kernels. Python numbers in a row's J mark structural zeros and ones
that the products skip.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # symmetric storage order


def _is_zero(value) -> bool:
    return isinstance(value, (int, float)) and value == 0


def dot3(j: tuple, v: tuple) -> jax.Array:
    """Σ j_i·v_i, skipping the structural zeros and ones that Python numbers mark in j."""
    total = 0.0
    for j_i, v_i in zip(j, v, strict=True):
        if _is_zero(j_i):
            continue
        total = total + (v_i if isinstance(j_i, (int, float)) and j_i == 1 else j_i * v_i)
    return total


def sym_mul(m: tuple, v: tuple) -> tuple:
    """M·v for a symmetric M in upper storage."""
    m00, m01, m02, m11, m12, m22 = m
    return (m00 * v[0] + m01 * v[1] + m02 * v[2],
            m01 * v[0] + m11 * v[1] + m12 * v[2],
            m02 * v[0] + m12 * v[1] + m22 * v[2])  # fmt: skip


def cholesky_solve(m: tuple, b: tuple) -> tuple:
    """M⁻¹·b through M = LLᵀ (M symmetric positive definite), forward and back substitution."""
    m00, m01, m02, m11, m12, m22 = m
    l00 = jnp.sqrt(m00)
    l10, l20 = m01 / l00, m02 / l00
    l11 = jnp.sqrt(m11 - l10 * l10)
    l21 = (m12 - l20 * l10) / l11
    l22 = jnp.sqrt(m22 - l20 * l20 - l21 * l21)
    y0 = b[0] / l00
    y1 = (b[1] - l10 * y0) / l11
    y2 = (b[2] - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return x0, x1, x2


def add_outer(m: tuple, weight: jax.Array, j: tuple) -> tuple:
    """M + weight·j·jᵀ (upper storage)."""
    return tuple(
        m_ab if _is_zero(j[a]) or _is_zero(j[b]) else m_ab + weight * (j[a] * j[b])
        for m_ab, (a, b) in zip(m, _UPPER, strict=True)
    )


def add_scaled(a: tuple, scale: jax.Array, j: tuple) -> tuple:
    """a + scale·j, skipping j's structural zeros."""
    return tuple(a_i if _is_zero(j_i) else a_i + j_i * scale for a_i, j_i in zip(a, j, strict=True))


class Row(NamedTuple):
    """One constraint row: J (a 3-tuple), aref, D = 1/R. `limit` > 0 marks a friction-loss row
    (cost ½D·x² while |D·x| < limit, linear beyond: a Huber cost), 0 a contact edge (cost
    ½D·min(x, 0)²); x = J·a − aref is the row's residual and −cost′(x) its force."""

    j: tuple
    aref: jax.Array
    d: jax.Array
    limit: float


def row_slope(row: Row, x: jax.Array) -> jax.Array:
    """cost′(x), i.e. minus the row's force (solver._update_constraint)."""
    if row.limit:
        return jnp.clip(row.d * x, -row.limit, row.limit)
    return row.d * jnp.minimum(x, 0.0)


def _row_cost(row: Row, x: jax.Array) -> jax.Array:
    if row.limit:
        quadratic = 0.5 * row.d * x * x
        linear = row.limit * jnp.abs(x) - 0.5 * row.limit * row.limit / row.d
        return jnp.where(jnp.abs(row.d * x) < row.limit, quadratic, linear)
    return 0.5 * row.d * jnp.square(jnp.minimum(x, 0.0))


def _row_curvature(row: Row, x: jax.Array) -> jax.Array:
    """cost″(x): D in the row's quadratic zone, else 0 (what enters the Newton Hessian)."""
    zone = jnp.abs(row.d * x) < row.limit if row.limit else x < 0
    return jnp.where(zone, row.d, 0.0)


class Problem(NamedTuple):
    """min_a ½(a − a₀)ᵀM(a − a₀) + Σ_r cost_r(J_r·a − aref_r)."""

    mass: tuple  # M, upper storage
    qacc_smooth: tuple  # a₀
    rows: list[Row]


def residuals(problem: Problem, qacc: tuple) -> list:
    """x_r = J_r·a − aref_r for every row."""
    return [dot3(row.j, qacc) - row.aref for row in problem.rows]


def total_cost(problem: Problem, qacc: tuple) -> jax.Array:
    """The solver's objective at qacc (MJX Context.cost: Gauss + constraint costs)."""
    delta = tuple(a - a0 for a, a0 in zip(qacc, problem.qacc_smooth, strict=True))
    gauss = 0.5 * dot3(delta, sym_mul(problem.mass, delta))
    xs = residuals(problem, qacc)
    return gauss + sum(_row_cost(row, x) for row, x in zip(problem.rows, xs, strict=True))


def _exact_line_search(problem: Problem, qacc: tuple, search: tuple, xs: list) -> jax.Array:
    """argmin over α ≥ 0 of the cost at qacc + α·search (module docstring)."""
    delta = tuple(a - a0 for a, a0 in zip(qacc, problem.qacc_smooth, strict=True))
    m_search = sym_mul(problem.mass, search)
    g1, g2 = dot3(m_search, delta), 0.5 * dot3(m_search, search)
    vs = [dot3(row.j, search) for row in problem.rows]
    terms = list(zip(problem.rows, xs, vs, strict=True))

    def derivative(alpha):
        total = g1 + 2 * g2 * alpha
        for row, x, v in terms:
            total = total + v * row_slope(row, x + alpha * v)
        return total

    kinks = []  # where a row changes zone: x + α·v = 0 (contact), D(x + α·v) = ±limit (friction)
    for row, x, v in terms:
        safe_v = jnp.where(v == 0, 1.0, v)
        for target in (row.limit / row.d, -row.limit / row.d) if row.limit else (0.0,):
            kinks.append(jnp.where(v == 0, -1.0, (target - x) / safe_v))
    lo = jnp.zeros_like(g1)  # the last kink (or 0) where the derivative is still ≤ 0
    for kink in kinks:
        lo = jnp.where((kink > lo) & (derivative(kink) <= 0), kink, lo)
    hi = jnp.full_like(lo, jnp.inf)  # the next kink after lo, if any
    for kink in kinks:
        hi = jnp.where((kink > lo) & (kink < hi), kink, hi)
    # the derivative is linear on [lo, hi] (on [lo, ∞) past the last kink: probe at lo + 1)
    probe = jnp.where(jnp.isfinite(hi), hi, lo + 1.0)
    d_lo = derivative(lo)
    rise = derivative(probe) - d_lo
    bracketed = (rise > 0) & (d_lo < 0)
    # α = lo + t·(probe − lo), t = −d_lo / rise (clipped to 1 where hi is finite, against
    # rounding), or lo off a bracket, written so that its LAST operation is the division: XLA
    # copies cheap operations into each consumer but computes a division once, so α's three
    # consumers (the new qacc) read it instead of each repeating the whole search (on a CPU that
    # was ~¾ of a Newton iteration's arithmetic; the result is the same to rounding)
    den = jnp.where(bracketed, rise, 1.0)
    push = jnp.where(bracketed, -d_lo, 0.0)
    push = jnp.where(jnp.isfinite(hi), jnp.minimum(push, den), push)
    return (lo * den + push * (probe - lo)) / den


def newton_iteration(problem: Problem, qacc: tuple) -> tuple:
    """One iteration of MuJoCo's primal Newton solver, with an exact line search."""
    xs = residuals(problem, qacc)
    delta = tuple(a - a0 for a, a0 in zip(qacc, problem.qacc_smooth, strict=True))
    grad, hessian = sym_mul(problem.mass, delta), problem.mass
    for row, x in zip(problem.rows, xs, strict=True):
        grad = add_scaled(grad, row_slope(row, x), row.j)
        hessian = add_outer(hessian, _row_curvature(row, x), row.j)
    search = tuple(-g for g in cholesky_solve(hessian, grad))
    alpha = _exact_line_search(problem, qacc, search, xs)
    return tuple(a + alpha * s for a, s in zip(qacc, search, strict=True))


def _zones(problem: Problem, qacc: tuple) -> tuple:
    """Each row's zone at qacc: contact 1 pushing / 0 slack; friction −1 / 0 (quadratic) / +1."""
    zones = []
    for row, x in zip(problem.rows, residuals(problem, qacc), strict=True):
        if row.limit:
            zones.append(jnp.where(row.d * x <= -row.limit, -1, jnp.where(row.d * x >= row.limit,
                                                                          1, 0)))  # fmt: skip
        else:
            zones.append((x < 0).astype(jnp.int32))
    return tuple(zones)


# the fixed-count loops: iterations written out per fori_loop trip
UNROLL_FACTORS = {"scan": 1, "scan2": 2, "scan3": 3}


def solve(problem: Problem, qacc_warmstart: tuple, iterations: int, loop: str) -> tuple:
    """The constrained acceleration: MJX's warm start (the better of the previous solve's qacc
    and qacc_smooth), then Newton iterations, at most `iterations` of them.

    `loop`: "scan" runs all `iterations` in a `lax.fori_loop` of static trip count (one copy of
    the iteration to compile; on a GPU no loop predicate is read back to the host); "scan2" and
    "scan3" the same loop with 2 or 3 iterations written out per trip (fewer trips, more to
    compile); "unrolled" writes them all out (straight-line code; slow to compile on a GPU,
    BENCHMARKS.md); "while" stops once no row changes zone in an iteration (then the last Newton
    step was exact: it minimised the quadratic of that zone pattern and stayed in it, so it is
    the minimiser), which on a CPU, where a loop predicate costs nothing, skips the iterations
    that warm-started steps do not need."""
    warm_better = total_cost(problem, qacc_warmstart) < total_cost(problem, problem.qacc_smooth)
    qacc = tuple(jnp.where(warm_better, w, s)
                 for w, s in zip(qacc_warmstart, problem.qacc_smooth, strict=True))  # fmt: skip
    if loop == "unrolled":
        for _ in range(iterations):
            qacc = newton_iteration(problem, qacc)
        return qacc
    if loop in UNROLL_FACTORS:
        return jax.lax.fori_loop(0, iterations, lambda _, a: newton_iteration(problem, a), qacc,
                                 unroll=UNROLL_FACTORS[loop])  # fmt: skip
    if loop != "while":
        raise ValueError(
            f"loop must be one of {', '.join([*UNROLL_FACTORS, 'while', 'unrolled'])}, got {loop!r}"
        )

    def body(carry: tuple) -> tuple:
        count, a, zones, converged = carry
        new_a = newton_iteration(problem, a)
        new_zones = _zones(problem, new_a)
        changes = [z == n for z, n in zip(zones, new_zones, strict=True)]
        same = functools.reduce(jnp.logical_and, changes)
        # On [B] lanes (the rollout kernel) a converged lane keeps its answer while the others
        # iterate, exactly what vmap does with a batched while_loop's per-lane predicate.
        a = tuple(jnp.where(converged, old, new) for old, new in zip(a, new_a, strict=True))
        zones = tuple(jnp.where(converged, old, new) for old, new in zip(zones, new_zones,
                                                                         strict=True))  # fmt: skip
        return count + 1, a, zones, converged | same

    def more(carry: tuple) -> jax.Array:
        count, _, _, converged = carry
        # min over int32, not jnp.all: Pallas' Triton backend has no boolean reduction
        return (count < iterations) & (jnp.min(converged.astype(jnp.int32)) == 0)

    start = (jnp.zeros((), jnp.int32), qacc, _zones(problem, qacc),
             jnp.zeros_like(qacc[0], dtype=bool))  # fmt: skip
    return jax.lax.while_loop(more, body, start)[1]
