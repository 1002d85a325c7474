"""The leg's MuJoCo model, and its MJX physics backend (`LegConfig.physics="mjx"`)
(docs/leg.md#mjx).

`load_mj_model` builds the MjModel that MJX, MuJoCo's C engine and the fused physics all run
(tests compare them on it), with the reference's load-time overrides applied: the timestep and the
ground-contact pair's solref/solimp (SimIF.cpp:942, 1008-1027), plus our MJX solver budget.

A physics backend is what the leg env (envs/leg/env.py) steps and reads the state through; both
(`MjxPhysics` here, `FusedPhysics` in fused/physics.py) have the same methods and keep the same
semantics as `mjx.Data` after `mjx.step`: qpos/qvel of s_k, the derived quantities (site
positions, contacts, contact forces) from the forward pass at s_{k−1}. Positions and velocities
come in the leg's order (hip height, θ_hip, θ_knee).
"""

from __future__ import annotations

import importlib.resources
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx
from mujoco.mjx._src import support  # contact_force: not re-exported by mujoco.mjx

from tdpo_jax.envs.leg.config import CONTACT_PARAMS, LegConfig
from tdpo_jax.envs.leg.mjx_solver import fixed_iteration_step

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
    xml = importlib.resources.files("tdpo_jax.envs.leg").joinpath(XML_FILE).read_text()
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
    `solver_loop` "fixed" runs every step with the whole solver budget (mjx_solver.py)."""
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


class MjxPhysics:
    """The leg stepped by `mjx.step` (the oracle; MJX's JAX implementation, never Warp)."""

    def __init__(self, mj_model: mujoco.MjModel, config: LegConfig):
        self.sys = mjx.put_model(mj_model, impl="jax")
        self.ids = leg_ids(mj_model, self.sys)
        self._data0 = mjx.make_data(self.sys)
        self._order = jnp.array([self.ids.qpos_slider, *self.ids.qpos_joints])
        self._config = config

    def init(self, qpos: jax.Array, qvel: jax.Array) -> mjx.Data:
        """mj_forward at (qpos, qvel) [3] each, in the leg's order."""
        data = self._data0.replace(
            qpos=self._data0.qpos.at[self._order].set(qpos.astype(self._data0.qpos.dtype)),
            qvel=self._data0.qvel.at[self._order].set(qvel.astype(self._data0.qvel.dtype)),
        )
        return mjx.forward(self.sys, data)

    def step(self, data: mjx.Data, ctrl: jax.Array, substeps: int) -> mjx.Data:
        return physics_step(self.sys, data.replace(ctrl=ctrl), substeps, self._config.solver_loop)

    def refresh(self, data: mjx.Data) -> mjx.Data:
        return refresh_positions(self.sys, data)

    def joint_state(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """(θ [2], ω [2]) of hip and knee."""
        return data.qpos[jnp.array(self.ids.qpos_joints)], data.qvel[jnp.array(self.ids.dof_joints)]

    def positions(self, data: mjx.Data) -> dict[str, jax.Array]:
        """hip_z, knee_z, foot_x, foot_z of the last forward pass."""
        sites, ids = data.site_xpos, self.ids
        return {"hip_z": sites[ids.site_hip, 2], "knee_z": sites[ids.site_knee, 2],
                "foot_x": sites[ids.site_foot, 0], "foot_z": sites[ids.site_foot, 2]}  # fmt: skip

    def contact_active(self, data: mjx.Data) -> jax.Array:
        return contact_active(data)

    def contact_force_z(self, data: mjx.Data) -> jax.Array:
        return contact_force_z(self.sys, data, self.ids.ncon)

    def is_finite(self, data: mjx.Data) -> jax.Array:
        return is_finite(data)

    def freeze_unstable(self, stable: jax.Array, stepped: mjx.Data, previous: mjx.Data) -> mjx.Data:
        return freeze_unstable(stable, stepped, previous)
