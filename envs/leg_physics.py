"""The leg's MuJoCo model and the physics-level helpers the env reads it through (§6.1).

`load_mj_model` builds the MjModel that both MJX and MuJoCo's C engine run (tests compare the two
on it), with the reference's load-time overrides applied: the timestep and the ground-contact
pair's solref/solimp (SimIF.cpp:942, 1008-1027), plus our solver budget.
"""

from __future__ import annotations

import importlib.resources
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx
from mujoco.mjx._src import support  # contact_force: not re-exported by mujoco.mjx

from tdpo_jax.envs.leg_config import CONTACT_PARAMS, LegConfig
from tdpo_jax.envs.leg_solver import fixed_iteration_step

XML_FILE = "leg.xml"


class LegIds(NamedTuple):
    """Static addresses into the model (Python ints / tuples, resolved once by name)."""

    qpos_slider: int
    qpos_joints: tuple[int, int]  # (hip, knee)
    dof_joints: tuple[int, int]  # (hip, knee)
    site_hip: int
    site_knee: int
    site_foot: int
    ncon: int  # contact slots of the ground pair (capsule-plane: 2, knee end then foot end)


def load_mj_model(config: LegConfig) -> mujoco.MjModel:
    """The leg's MjModel from the packaged leg.xml, with the config's overrides applied."""
    xml = importlib.resources.files("tdpo_jax.envs").joinpath(XML_FILE).read_text()
    model = mujoco.MjModel.from_xml_string(xml)
    model.opt.timestep = config.physics_timestep
    model.opt.iterations = config.solver_iterations
    model.opt.ls_iterations = config.solver_ls_iterations
    model.opt.tolerance = config.solver_tolerance
    solref, solimp = CONTACT_PARAMS[config.ground_contact]
    pair = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PAIR, "ground-contact")
    model.pair_solref[pair] = solref
    model.pair_solimp[pair] = solimp
    return model


def leg_ids(model: mujoco.MjModel, sys: mjx.Model) -> LegIds:
    """Resolves joint, dof and site addresses by name and checks the contact layout."""

    joint = model.joint
    ncon = mjx.make_data(sys)._impl.ncon
    pair = (model.geom("ground").id, model.geom("lowerleg-limb").id)
    if ncon != 2 or model.npair != 1 or (model.pair_geom1[0], model.pair_geom2[0]) != pair:
        raise ValueError("expected only the ground/lowerleg-limb pair, with 2 contact slots")
    return LegIds(
        qpos_slider=int(joint("slider").qposadr[0]),
        qpos_joints=(int(joint("hip").qposadr[0]), int(joint("knee").qposadr[0])),
        dof_joints=(int(joint("hip").dofadr[0]), int(joint("knee").dofadr[0])),
        site_hip=model.site("hip-center").id,
        site_knee=model.site("knee-center").id,
        site_foot=model.site("foot-center").id,
        ncon=ncon,
    )


def physics_step(
    sys: mjx.Model, data: mjx.Data, substeps: int, solver_loop: str = "while"
) -> mjx.Data:
    """`substeps` MJX steps with the same ctrl. The result's kinematics (site_xpos, contacts)
    are those of the last step's starting state, as after the reference's mj_step1.
    `solver_loop` "fixed" runs every step with the whole solver budget (leg_solver.py)."""
    step = mjx.step if solver_loop == "while" else fixed_iteration_step
    if substeps == 1:
        return step(sys, data)
    data, _ = jax.lax.scan(lambda d, _: (step(sys, d), None), data, None, length=substeps)
    return data


def refresh_positions(sys: mjx.Model, data: mjx.Data) -> mjx.Data:
    """Kinematics and contacts of data's current qpos (mj_step1 after mj_step; no solve)."""
    return mjx.collision(sys, mjx.kinematics(sys, data))


def is_finite(data: mjx.Data) -> jax.Array:
    """The reference's stability check (mj_isStable): qpos, qvel and qacc all finite."""
    return (
        jnp.all(jnp.isfinite(data.qpos))
        & jnp.all(jnp.isfinite(data.qvel))
        & jnp.all(jnp.isfinite(data.qacc))
    )


def freeze_unstable(stable: jax.Array, stepped: mjx.Data, previous: mjx.Data) -> mjx.Data:
    """`stepped`, or where not `stable` the state of `previous` (the reference stops stepping).

    Only the integrated state is selected: every derived field is recomputed from it by the
    next forward pass, and a where over all of mjx.Data costs ~10% of a CPU step.
    """
    fields = ("qpos", "qvel", "act", "qacc_warmstart", "time")
    return stepped.replace(
        **{f: jnp.where(stable, getattr(stepped, f), getattr(previous, f)) for f in fields}
    )


def contact_active(data: mjx.Data) -> jax.Array:
    """[ncon] bool: the ground pair's contact slots that MuJoCo would list (penetration)."""
    return data._impl.contact.dist < 0


def contact_force_z(sys: mjx.Model, data: mjx.Data, ncon: int) -> jax.Array:
    """[ncon] world-z force of each ground contact slot, from data's last constraint solve."""
    return jnp.stack(
        [support.contact_force(sys, data, i, to_world_frame=True)[2] for i in range(ncon)]
    )


def foot_force_z(
    sys: mjx.Model, solved: mjx.Data, collided: mjx.Data, ncon: int
) -> tuple[jax.Array, jax.Array]:
    """Ground force on the lower leg as the reference's `_get_contact_state` reads it.

    The reference loops over the contacts of the state being rewarded and keeps the LAST match
    (MJX slot order: knee end, then foot end, as MuJoCo's plane-capsule), and reads its force
    with mj_contactForce right after mj_step1, when efc_force still holds the PREVIOUS solve.
    So the activity comes from `collided` (the rewarded state) and the force from `solved`.

    Returns:
      (F_z [], in_contact [] bool); F_z = 0 without contact.
    """
    active = contact_active(collided)
    force = contact_force_z(sys, solved, ncon)
    picked = jnp.zeros((), force.dtype)
    for i in range(ncon):
        picked = jnp.where(active[i], force[i], picked)
    return picked, jnp.any(active)
