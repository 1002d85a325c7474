"""Constants of the leg's MjModel for the fused physics (envs/leg/fused/physics.py), read and
checked once.

`fused_model` turns the MjModel that MJX and MuJoCo's C engine run (mjx_physics.load_mj_model)
into Python floats, applying MuJoCo's clamps of the solver parameters (constraint._kbi) where they
are constant, and refuses a model whose structure the closed-form dynamics would get wrong.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco

MJ_MINVAL = 1e-15  # mujoco.mjMINVAL
MJ_MINIMP, MJ_MAXIMP = 0.0001, 0.9999  # mujoco.mjMINIMP, mujoco.mjMAXIMP


class FusedModel(NamedTuple):
    """The leg model's constants as Python floats (read once from the MjModel)."""

    timestep: float
    gravity: float  # g > 0, along −z
    mass_total: float  # base + thigh + shank
    mass_shank: float
    thigh_length: float  # l₁, hip → knee
    shank_length: float  # l₂, knee → foot site
    capsule_radius: float
    capsule_ends: tuple[float, float]  # shank-frame distances of the capsule's two ends, knee first
    inertia_hip: float  # M[1, 1] less the m_s·l₁² term: I_thigh + I_shank + armature_hip
    inertia_knee: float  # M[2, 2]: I_shank + armature_knee
    inertia_shank: float  # M[1, 2]
    damping: tuple[float, float, float]  # per dof (slider, hip, knee)
    frictionloss: tuple[float, float, float]
    friction_b: tuple[float, float, float]  # friction rows: aref = −b·q̇
    friction_d: tuple[float, float, float]  # friction rows: D = 1/R
    contact_solref: tuple[float, float]  # (timeconst, dampratio), timeconst ≥ 2·timestep
    contact_solimp: tuple[float, float, float, float, float]  # clipped as MuJoCo does
    contact_mu: float
    contact_invweight: float  # pyramidal, common to all edges


def fused_model(model: mujoco.MjModel) -> FusedModel:
    """Reads the constants of the leg's MjModel; refuses a model this physics does not describe."""
    body = {model.body(i).name: i for i in range(model.nbody)}
    base, thigh, shank = body["base"], body["upperleg"], body["lowerleg"]
    geom = model.geom("lowerleg-limb").id
    _check_structure(model, base, thigh, shank, geom)
    dt = float(model.opt.timestep)

    def kbi_constants(solref, solimp):
        timeconst, dampratio = max(float(solref[0]), 2 * dt), float(solref[1])
        dmin, dmax = (min(max(float(v), MJ_MINIMP), MJ_MAXIMP) for v in solimp[:2])
        width = max(MJ_MINVAL, float(solimp[2]))
        mid, power = min(max(float(solimp[3]), MJ_MINIMP), MJ_MAXIMP), max(1.0, float(solimp[4]))
        return (timeconst, dampratio), (dmin, dmax, width, mid, power)

    friction_b, friction_d = [], []
    for dof in range(3):
        (timeconst, _), (dmin, dmax, *_) = kbi_constants(model.dof_solref[dof],
                                                         model.dof_solimp[dof])  # fmt: skip
        friction_b.append(2.0 / (dmax * timeconst))
        # friction rows have pos = 0, so imp = dmin
        r = max(float(model.dof_invweight0[dof]) * (1 - dmin) / dmin, MJ_MINVAL)
        friction_d.append(1.0 / r)
    solref, solimp = kbi_constants(model.pair_solref[0], model.pair_solimp[0])
    mu = float(model.pair_friction[0, 0])
    invweight = float(model.body_invweight0[shank, 0])  # the world's is 0
    invweight = (invweight + mu * mu * invweight) * 2 * mu * mu / float(model.opt.impratio)
    half = float(model.geom_size[geom, 1])
    center = float(model.geom_pos[geom, 2])
    thigh_length = -float(model.body_pos[shank, 2])
    m_shank = float(model.body_mass[shank])
    return FusedModel(
        timestep=dt,
        gravity=-float(model.opt.gravity[2]),
        mass_total=float(model.body_mass[base] + model.body_mass[thigh] + m_shank),
        mass_shank=m_shank,
        thigh_length=thigh_length,
        shank_length=-float(model.site_pos[model.site("foot-center").id, 2]),
        capsule_radius=float(model.geom_size[geom, 0]),
        capsule_ends=(-(center + half), -(center - half)),
        inertia_hip=float(
            model.body_inertia[thigh, 1] + model.body_inertia[shank, 1] + model.dof_armature[1]
        ),  # fmt: skip
        inertia_knee=float(model.body_inertia[shank, 1] + model.dof_armature[2]),
        inertia_shank=float(model.body_inertia[shank, 1]),
        damping=tuple(float(v) for v in model.dof_damping),
        frictionloss=tuple(float(v) for v in model.dof_frictionloss),
        friction_b=tuple(friction_b),
        friction_d=tuple(friction_d),
        contact_solref=solref,
        contact_solimp=solimp,
        contact_mu=mu,
        contact_invweight=invweight,
    )


def _check_structure(model: mujoco.MjModel, base: int, thigh: int, shank: int, geom: int) -> None:
    """The assumptions the closed-form dynamics make, each checked on the model."""
    m = mujoco
    checks = {
        "3 joints: slider along +z, then two hinges about −y": (
            model.njnt == 3
            and list(model.jnt_type)
            == [m.mjtJoint.mjJNT_SLIDE, m.mjtJoint.mjJNT_HINGE, m.mjtJoint.mjJNT_HINGE]  # fmt: skip
            and list(model.jnt_axis[0]) == [0, 0, 1]
            and all(list(model.jnt_axis[j]) == [0, -1, 0] for j in (1, 2))
            and not model.jnt_pos.any()
            and list(model.jnt_bodyid) == [base, thigh, shank]
        ),
        "bodies unrotated, the hip above the slider, the knee below the hip on the thigh": (
            all(list(q) == [1, 0, 0, 0] for q in model.body_quat[1:])
            and model.body_pos[base, 0] == 0
            and model.body_pos[base, 2] == model.qpos0[0]
            and model.body_pos[thigh, 0] == 0
            and model.body_pos[thigh, 2] == 0
            and model.body_pos[shank, 0] == 0
            and model.body_pos[shank, 1] == 0
            and model.qpos0[1] == -math.pi / 2
            and model.qpos0[2] == 0
        ),  # fmt: skip
        "centres of mass on the joint axes, principal axes unrotated": (
            not model.body_ipos[1:, 0].any()
            and not model.body_ipos[1:, 2].any()
            and all(list(q) == [1, 0, 0, 0] for q in model.body_iquat[1:])
        ),  # fmt: skip
        "only the ground-plane/shank-capsule pair collides, condim 3, no margin": (
            model.npair == 1
            and model.pair_dim[0] == 3
            and model.pair_geom1[0] == model.geom("ground").id
            and model.pair_geom2[0] == geom
            and model.geom_type[geom] == m.mjtGeom.mjGEOM_CAPSULE
            and list(model.geom_quat[geom]) == [1, 0, 0, 0]
            and model.geom_pos[geom, 0] == 0
            and model.pair_margin[0] == 0
            and model.pair_gap[0] == 0
            and not model.geom_contype.any()
            and not model.geom_conaffinity.any()
            and not model.geom_pos[model.geom("ground").id].any()
        ),  # fmt: skip
        "Euler, pyramidal Newton, no disabled features, gravity along −z": (
            model.opt.integrator == m.mjtIntegrator.mjINT_EULER
            and model.opt.cone == m.mjtCone.mjCONE_PYRAMIDAL
            and model.opt.disableflags == 0
            and model.opt.enableflags == 0
            and not model.opt.gravity[:2].any()
            and all(model.pair_solref[0] > 0)
            and all(model.dof_solref[:, 0] > 0)
        ),  # fmt: skip
        "two motors on hip and knee, gear 1, no stiffness": (
            model.nu == 2
            and list(model.actuator_trnid[:, 0]) == [1, 2]
            and all(model.actuator_gear[:, 0] == 1)
            and not model.actuator_biasprm.any()
            and not model.jnt_stiffness.any()
        ),  # fmt: skip
    }
    failed = [name for name, ok in checks.items() if not ok]
    if failed:
        raise ValueError(f"the fused leg physics does not describe this model: {failed}")
