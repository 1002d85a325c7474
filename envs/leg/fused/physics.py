"""The leg's physics as straight-line per-lane JAX arithmetic (`LegConfig.physics="fused"`).

Why our own physics: MJX is general (any MJCF), so one step of this 3-DOF model is hundreds of small
kernels (kinematic tree scans, [11 × 3] products, a Cholesky, a solver loop whose predicate the GPU
reads back every iteration) and costs ~0.9 ms on an H100 however few lanes run: the 8000-step leg is
latency-bound (docs/performance.md#what-bounds-an-iteration). Nothing maintained computes MuJoCo's
soft-contact step for a fixed planar chain at kernel-launch latency, so this module writes that one
model out by hand as scalar arithmetic per lane, which XLA fuses into few kernels.

It is MJX's step for this model, term by term (the oracle: mujoco/mjx/_src/smooth.py,
constraint.py, solver.py, forward.py, collision_primitive.py; tests/envs/leg/test_leg_fused.py
checks it per step against MJX with a converged solver, and along trajectories against MuJoCo's C
engine):
* kinematics of the slider-hip-knee chain in the x-z plane (both hinge axes are −y; qpos is
  (hip height, θ_hip, θ_knee): the thigh points at angle θ_hip, the shank at θ_hip + θ_knee);
* the joint-space mass matrix: the links' centres of mass lie on their joint axes
  (docs/leg.md#model), so
  M = [[m_total, m_s·l₁·cos θ_h, 0], [·, I_t + I_s + m_s·l₁² + a_h, I_s], [·, ·, I_s + a_k]];
  the bias force is gravity plus one Coriolis term, −m_s·l₁·sin θ_h·θ̇_h² on the slider;
* passive joint damping, the two motors (gear 1), qacc_smooth = M⁻¹·qfrc_smooth;
* constraints: one friction-loss row per joint (`_efc_friction`: J = e_i, aref = −b·q̇_i), and
  the capsule-plane contact at both capsule ends (`plane_capsule`: the contact point halfway into
  the penetration) with a pyramidal cone, condim 3: per contact the edges n ± μ·t₁, n ± μ·t₂
  (`_efc_contact_pyramidal`). Only x moves tangentially, so the two edges along y are the normal
  row twice: they are one row of twice the stiffness (same cost, gradient, Hessian and force);
* MuJoCo's soft-constraint model (`_kbi`, `make_constraint`): impedance from solimp at |dist|,
  aref = −b·J·q̇ − k·imp·dist from solref, R = invweight·(1 − imp)/imp from the model's inverse
  weights (pyramidal: invweight·(1 + μ²)·2μ²/impratio);
* the constraint solve (envs/leg/fused/solver.py: MJX's warm start, then exact Newton iterations,
  a static number of them: `LegConfig.fused_iterations`);
* Euler with the joint damping integrated implicitly (`forward.euler`), semi-implicit in position.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from tdpo_jax.envs.leg.fused.model import MJ_MINVAL, FusedModel, fused_model
from tdpo_jax.envs.leg.fused.solver import (
    Problem,
    Row,
    add_scaled,
    cholesky_solve,
    dot3,
    residuals,
    row_slope,
    solve,
)


class FusedData(NamedTuple):
    """Physics state s_k and what the last forward pass derived, like `mjx.Data` after
    `mjx.step` (qpos/qvel of s_k, the rest from the forward pass at s_{k−1})."""

    qpos: jax.Array  # [3] (hip height, θ_hip, θ_knee)
    qvel: jax.Array  # [3]
    qacc: jax.Array  # [3] the last solve's acceleration (the next solve's warm start)
    site_xz: jax.Array  # [3, 2] (x, z) of the hip, knee and foot sites
    contact_dist: jax.Array  # [2] signed distances of the capsule's knee and foot ends
    contact_force_z: jax.Array  # [2] world-z ground force at each end (0 without contact)
    time: jax.Array  # []


class Kinematics(NamedTuple):
    """Positions in the x-z plane (the hip is at x = 0)."""

    hip_z: jax.Array
    knee: tuple  # (x, z)
    foot: tuple  # (x, z)
    ends: tuple  # the capsule's (knee end, foot end), each (x, z)

    def site_xz(self) -> jax.Array:
        hip = (jnp.zeros_like(self.hip_z), self.hip_z)
        return jnp.stack([jnp.stack(hip), jnp.stack(self.knee), jnp.stack(self.foot)])


def kinematics(fm: FusedModel, qpos: jax.Array) -> Kinematics:
    """Site and capsule-end positions of `qpos` (MJX kinematics + the capsule's geometry)."""
    hip_z, hip, knee = qpos[0], qpos[1], qpos[2]
    thigh = (jnp.cos(hip), jnp.sin(hip))
    shank = (jnp.cos(hip + knee), jnp.sin(hip + knee))
    knee_xz = (fm.thigh_length * thigh[0], hip_z + fm.thigh_length * thigh[1])

    def along_shank(distance: float) -> tuple:
        return tuple(knee_xz[i] + distance * shank[i] for i in range(2))

    ends = tuple(along_shank(d) for d in fm.capsule_ends)
    return Kinematics(hip_z, knee_xz, along_shank(fm.shank_length), ends)


def _impedance(solimp: tuple, dist: jax.Array) -> jax.Array:
    """MuJoCo's impedance at violation |dist| (constraint._kbi)."""
    dmin, dmax, width, mid, power = solimp
    x = jnp.abs(dist) / width
    p = int(power) if float(power).is_integer() else power  # an integer power multiplies exactly
    y_low = (1.0 / mid ** (power - 1)) * x**p
    y_high = 1 - (1.0 / (1 - mid) ** (power - 1)) * (1 - x) ** p
    imp = dmin + jnp.where(x < mid, y_low, y_high) * (dmax - dmin)
    return jnp.where(x > 1.0, dmax, jnp.clip(imp, dmin, dmax))


def _contact_rows(fm: FusedModel, kin: Kinematics, qvel: tuple) -> tuple[list[Row], jax.Array]:
    """Three pyramid rows per capsule end (n + μt, n − μt, and n twice) and the ends' distances."""
    (timeconst, dampratio), solimp = fm.contact_solref, fm.contact_solimp
    dmax, mu = solimp[1], fm.contact_mu
    stiffness = 1 / (dmax * dmax * timeconst * timeconst * dampratio * dampratio)
    damping = 2 / (dmax * timeconst)
    rows, dists = [], []
    for end_x, end_z in kin.ends:
        dist = end_z - fm.capsule_radius  # the ground plane is z = 0
        point_z = end_z - (fm.capsule_radius + 0.5 * dist)  # plane_capsule's contact point
        normal = (1.0, end_x, end_x - kin.knee[0])  # ∂(point z)/∂q: slider, hip (x 0), knee
        tangent = (0.0, -(point_z - kin.hip_z), -(point_z - kin.knee[1]))  # ∂(point x)/∂q
        active = dist < 0  # MJX zeroes J and pos of a contact slot that is not penetrating
        imp = _impedance(solimp, dist)
        d = jnp.where(active, 1.0 / jnp.maximum(fm.contact_invweight * (1 - imp) / imp, MJ_MINVAL),
                      0.0)  # fmt: skip
        edges = (
            (tuple(n + mu * t for n, t in zip(normal, tangent, strict=True)), 1.0),
            (tuple(n - mu * t for n, t in zip(normal, tangent, strict=True)), 1.0),
            (normal, 2.0),
        )
        for j, weight in edges:
            aref = jnp.where(active, -damping * dot3(j, qvel) - stiffness * imp * dist, 0.0)
            rows.append(Row(j, aref, weight * d, 0.0))
        dists.append(dist)
    return rows, tuple(dists)


def _friction_rows(fm: FusedModel, qvel: tuple) -> list[Row]:
    """One friction-loss row per joint: J = e_i, pos = 0 (so imp = dmin), aref = −b·q̇_i."""
    rows = []
    for i in range(3):
        j = tuple(1.0 if k == i else 0.0 for k in range(3))
        rows.append(Row(j, -fm.friction_b[i] * qvel[i], fm.friction_d[i], fm.frictionloss[i]))
    return rows


def _smooth(fm: FusedModel, qpos: jax.Array, qvel: tuple, ctrl: jax.Array) -> tuple:
    """(M, qfrc_smooth): the mass matrix, and passive − bias + actuator forces."""
    ml = fm.mass_shank * fm.thigh_length
    cos_h, sin_h = jnp.cos(qpos[1]), jnp.sin(qpos[1])
    one = jnp.ones_like(cos_h)
    mass = (fm.mass_total * one, ml * cos_h, 0.0 * one,
            (fm.inertia_hip + ml * fm.thigh_length) * one, fm.inertia_shank * one,
            fm.inertia_knee * one)  # fmt: skip
    bias = (fm.gravity * fm.mass_total - ml * sin_h * qvel[1] * qvel[1], fm.gravity * ml * cos_h)
    qfrc = (-fm.damping[0] * qvel[0] - bias[0],
            -fm.damping[1] * qvel[1] - bias[1] + ctrl[0],
            -fm.damping[2] * qvel[2] + ctrl[1])  # fmt: skip
    return mass, qfrc


class Forward(NamedTuple):
    """What one forward pass at a state derives (mj_forward)."""

    qacc: tuple  # the constrained acceleration
    mass: tuple  # M, upper storage
    qfrc: tuple  # qfrc_smooth + qfrc_constraint
    kinematics: Kinematics
    contact_dist: tuple  # (knee end, foot end)
    contact_force_z: tuple  # (knee end, foot end)


def forward(
    fm: FusedModel,
    qpos: jax.Array,
    qvel: jax.Array,
    ctrl: jax.Array,
    qacc_warmstart: jax.Array,
    iterations: int,
    loop: str = "unrolled",
) -> Forward:
    """Kinematics, contacts, smooth dynamics and the constraint solve at (qpos, qvel, ctrl)."""
    v = (qvel[0], qvel[1], qvel[2])
    kin = kinematics(fm, qpos)
    mass, qfrc_smooth = _smooth(fm, qpos, v, ctrl)
    contact_rows, dists = _contact_rows(fm, kin, v)
    rows = _friction_rows(fm, v) + contact_rows
    problem = Problem(mass, cholesky_solve(mass, qfrc_smooth), rows)
    warm = (qacc_warmstart[0], qacc_warmstart[1], qacc_warmstart[2])
    qacc = solve(problem, warm, iterations, loop)
    forces = [-row_slope(row, x) for row, x in zip(rows, residuals(problem, qacc), strict=True)]
    qfrc = qfrc_smooth
    for row, force in zip(rows, forces, strict=True):
        qfrc = add_scaled(qfrc, force, row.j)
    # every contact row's force lies along the normal (world z): the pyramid's normal force is
    # the sum of its edges' (support.contact_force, _decode_pyramid)
    edges = forces[len(rows) - len(contact_rows) :]
    force_z = (edges[0] + edges[1] + edges[2], edges[3] + edges[4] + edges[5])
    return Forward(qacc, mass, qfrc, kin, dists, force_z)


class LaneStep(NamedTuple):
    """One step on lanes: the new state and what the forward pass at the old one derived."""

    qpos: tuple  # (hip height, θ_hip, θ_knee) of s_{k+1}
    qvel: tuple
    qacc: tuple  # the solve's acceleration at s_k
    kinematics: Kinematics  # of s_k
    contact_dist: tuple  # of s_k
    contact_force_z: tuple  # of the solve at s_k


def step_lanes(fm: FusedModel, qpos: tuple, qvel: tuple, qacc: tuple, ctrl: tuple,
               iterations: int, loop: str = "unrolled") -> LaneStep:  # fmt: skip
    """mj_step on scalars or [B] lanes (3-tuples): the forward pass at (qpos, qvel), then Euler
    with implicit joint damping. `step` is this on arrays; the rollout kernel calls it on lanes."""
    f = forward(fm, qpos, qvel, ctrl, qacc, iterations, loop)
    h = fm.timestep
    m00, m01, m02, m11, m12, m22 = f.mass
    damped = (m00 + h * fm.damping[0], m01, m02, m11 + h * fm.damping[1], m12,
              m22 + h * fm.damping[2])  # fmt: skip
    accel = cholesky_solve(damped, f.qfrc)
    new_qvel = tuple(v + h * a for v, a in zip(qvel, accel, strict=True))
    new_qpos = tuple(q + h * v for q, v in zip(qpos, new_qvel, strict=True))
    return LaneStep(new_qpos, new_qvel, f.qacc, f.kinematics, f.contact_dist, f.contact_force_z)


def step(fm: FusedModel, data: FusedData, ctrl: jax.Array, iterations: int,
         loop: str = "unrolled") -> FusedData:  # fmt: skip
    """mj_step: the forward pass at data's state, then Euler with implicit joint damping."""
    s = step_lanes(fm, tuple(data.qpos), tuple(data.qvel), tuple(data.qacc), tuple(ctrl),
                   iterations, loop)  # fmt: skip
    return FusedData(
        qpos=jnp.stack(s.qpos),
        qvel=jnp.stack(s.qvel),
        qacc=jnp.stack(s.qacc),
        site_xz=s.kinematics.site_xz(),
        contact_dist=jnp.stack(s.contact_dist),
        contact_force_z=jnp.stack(s.contact_force_z),
        time=data.time + fm.timestep,
    )


def init_data(fm: FusedModel, qpos: jax.Array, qvel: jax.Array, iterations: int,
              loop: str = "unrolled") -> FusedData:  # fmt: skip
    """mj_forward at (qpos, qvel) with zero ctrl and no warm start (what the MJX env's reset
    does with `mjx.forward` on fresh data)."""
    zeros = jnp.zeros_like(qpos)
    f = forward(fm, qpos, qvel, zeros[:2], zeros, iterations, loop)
    return FusedData(qpos, qvel, jnp.stack(f.qacc), f.kinematics.site_xz(),
                     jnp.stack(f.contact_dist), jnp.stack(f.contact_force_z),
                     jnp.zeros((), qpos.dtype))  # fmt: skip


def refresh_positions(fm: FusedModel, data: FusedData) -> FusedData:
    """Kinematics and contact distances of data's qpos; forces unchanged (mj_step1 after a step)."""
    kin = kinematics(fm, data.qpos)
    return data._replace(site_xz=kin.site_xz(), contact_dist=jnp.stack(end_distances(fm, kin)))


def end_distances(fm: FusedModel, kin: Kinematics) -> tuple:
    """Signed heights above the ground of the capsule's (knee end, foot end)."""
    return tuple(end_z - fm.capsule_radius for _, end_z in kin.ends)


def resolve_loop(loop: str) -> str:
    """LegConfig.fused_loop with "auto" resolved for JAX's default backend: "while" on a CPU,
    where the early exit is free, "scan3" elsewhere: a GPU would read every iteration's loop
    predicate back to the host, and each trip of a static loop costs launch latency of its own,
    so the six iterations run as two trips of three (on an H200, BENCHMARKS.md: a reference
    iteration 0.885 s against 1.138 s with one iteration per trip, in one run)."""
    if loop == "auto":
        return "while" if jax.default_backend() == "cpu" else "scan3"
    return loop


class FusedPhysics:
    """The leg stepped by this module: the same methods as `mjx_physics.MjxPhysics`."""

    def __init__(self, mj_model, config):
        self.model = fused_model(mj_model)
        self.iterations = config.fused_iterations
        self.loop = resolve_loop(config.fused_loop)

    def init(self, qpos: jax.Array, qvel: jax.Array) -> FusedData:
        """mj_forward at (qpos, qvel) [3] each, in the leg's order."""
        return init_data(self.model, qpos, qvel, self.iterations, self.loop)

    def step(self, data: FusedData, ctrl: jax.Array, substeps: int) -> FusedData:
        ctrl = ctrl.astype(data.qpos.dtype)

        def one(d: FusedData) -> FusedData:
            return step(self.model, d, ctrl, self.iterations, self.loop)

        if substeps == 1:
            return one(data)
        return jax.lax.scan(lambda d, _: (one(d), None), data, None, substeps)[0]

    def refresh(self, data: FusedData) -> FusedData:
        return refresh_positions(self.model, data)

    def joint_state(self, data: FusedData) -> tuple[jax.Array, jax.Array]:
        """(θ [2], ω [2]) of hip and knee."""
        return data.qpos[1:], data.qvel[1:]

    def positions(self, data: FusedData) -> dict[str, jax.Array]:
        """hip_z, knee_z, foot_x, foot_z of the last forward pass."""
        xz = data.site_xz
        return {"hip_z": xz[0, 1], "knee_z": xz[1, 1], "foot_x": xz[2, 0], "foot_z": xz[2, 1]}

    def contact_active(self, data: FusedData) -> jax.Array:
        return data.contact_dist < 0

    def contact_force_z(self, data: FusedData) -> jax.Array:
        return data.contact_force_z

    def is_finite(self, data: FusedData) -> jax.Array:
        """MuJoCo's stability check (mj_isStable): qpos, qvel and qacc all finite."""
        return jnp.all(jnp.isfinite(jnp.concatenate([data.qpos, data.qvel, data.qacc])))

    def freeze_unstable(self, stable: jax.Array, stepped: FusedData, previous: FusedData):
        """`stepped`, or where not `stable` the integrated state of `previous`."""
        return stepped._replace(
            qpos=jnp.where(stable, stepped.qpos, previous.qpos),
            qvel=jnp.where(stable, stepped.qvel, previous.qvel),
            qacc=jnp.where(stable, stepped.qacc, previous.qacc),
            time=jnp.where(stable, stepped.time, previous.time),
        )
