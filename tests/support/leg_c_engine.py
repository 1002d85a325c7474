"""MuJoCo's C engine as the reference for the leg's physics backends (same MjModel, same controls).

`mujoco.mj_step` and a backend's step (`mjx.step`, or the fused physics) run the model of
`mjx_physics.load_mj_model` from the same (qpos, qvel) under the same ctrl sequence; comparing the
trajectories checks the port and the solver budget (tests/envs/leg/test_leg_c_engine.py,
experiments/validate_leg.py, experiments/bench_env.py). Host-side numpy, float64.
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from tdpo_jax.envs.leg.mjx_solver import fixed_iteration_step

# A drop with a bent knee from 0.45 m (the foot lands after ≈0.2 s = 800 steps), then contact.
DROP_QPOS = (0.45, -1.2, -1.6)


def drop_torques(steps: int, dt: float, seed: int = 0) -> np.ndarray:
    """An open-loop torque sequence [steps, 2]: smooth sinusoids plus small random steps.

    Amplitudes stay within the motors' range (≤ 1.5 N·m), so the leg swings, lands and keeps
    moving on the ground instead of settling, which exercises the contact solver throughout.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * dt
    hip = 0.4 * np.sin(2 * np.pi * 3.0 * t) - 0.2
    knee = 0.8 * np.sin(2 * np.pi * 5.0 * t + 1.0) + 0.3
    jumps = np.repeat(rng.uniform(-0.5, 0.5, (steps // 200 + 1, 2)), 200, axis=0)[:steps]
    return np.stack([hip, knee], axis=1) + jumps


def c_engine_trajectory(
    model: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray, ctrls: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """mj_step under ctrls [T, nu], starting with mj_forward.

    Returns:
      (qpos [T+1, nq], qvel [T+1, nv], ncon [T]): ncon[k] counts the contacts of step k's start
      state (what mj_step collided), so `ncon > 0` marks the steps in ground contact.
    """
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)
    qposes, qvels, ncons = [data.qpos.copy()], [data.qvel.copy()], []
    for ctrl in ctrls:
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
        qposes.append(data.qpos.copy())
        qvels.append(data.qvel.copy())
        ncons.append(data.ncon)
    return np.array(qposes), np.array(qvels), np.array(ncons)


def mjx_trajectory(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    qvel: np.ndarray,
    ctrls: np.ndarray,
    solver_loop: str = "while",
) -> tuple[np.ndarray, np.ndarray]:
    """The same as `c_engine_trajectory` with mjx.step (impl "jax"), in JAX's default float;
    `solver_loop` "fixed" uses `mjx_solver.fixed_iteration_step` (LegConfig.solver_loop)."""
    mjx_step = mjx.step if solver_loop == "while" else fixed_iteration_step
    sys = mjx.put_model(model, impl="jax")
    data = mjx.make_data(sys)
    data = mjx.forward(sys, data.replace(qpos=jnp.asarray(qpos), qvel=jnp.asarray(qvel)))
    return _scan_trajectory(lambda d, c: mjx_step(sys, d.replace(ctrl=c)), data, ctrls)


def warp_trajectory(
    model: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray, ctrls: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The same as `c_engine_trajectory` with MuJoCo Warp's step (float32, Warp's CPU device):
    what the bench's Warp rows run (tdpo_jax.bench.warp_peer)."""
    import mujoco_warp as mjw
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    with wp.ScopedDevice("cpu"):
        m, d = mjw.put_model(model), mjw.make_data(model, nworld=1)
        d.qpos.assign(np.asarray(qpos, np.float32)[None])
        d.qvel.assign(np.asarray(qvel, np.float32)[None])
        mjw.forward(m, d)
        # copies: on a CPU device .numpy() is a view of the array Warp keeps stepping
        qposes, qvels = [d.qpos.numpy()[0].copy()], [d.qvel.numpy()[0].copy()]
        for ctrl in ctrls:
            d.ctrl.assign(np.asarray(ctrl, np.float32)[None])
            mjw.step(m, d)
            qposes.append(d.qpos.numpy()[0].copy())
            qvels.append(d.qvel.numpy()[0].copy())
    return np.array(qposes), np.array(qvels)


def backend_trajectory(
    physics, qpos: np.ndarray, qvel: np.ndarray, ctrls: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The same as `c_engine_trajectory` through a leg physics backend (`env.physics`: MJX or
    the fused physics), whose qpos order (slider, hip, knee) is the model's."""
    data = physics.init(jnp.asarray(qpos), jnp.asarray(qvel))
    return _scan_trajectory(lambda d, c: physics.step(d, c, 1), data, ctrls)


def _scan_trajectory(step, data, ctrls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    @jax.jit
    def run(data, ctrls: jax.Array) -> tuple[jax.Array, jax.Array]:
        def body(d, ctrl: jax.Array) -> tuple:
            d = step(d, ctrl)
            return d, (d.qpos, d.qvel)

        return jax.lax.scan(body, data, ctrls)[1]

    qposes, qvels = run(data, jnp.asarray(ctrls))
    first = lambda x0, xs: np.concatenate([np.asarray(x0)[None], np.asarray(xs)])  # noqa: E731
    return first(data.qpos, qposes), first(data.qvel, qvels)


def c_engine_reference(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of `model` with MuJoCo's default, converged solver budget (what the reference ran)."""
    reference = copy.deepcopy(model)
    defaults = mujoco.MjOption()
    reference.opt.iterations = defaults.iterations
    reference.opt.ls_iterations = defaults.ls_iterations
    reference.opt.tolerance = defaults.tolerance
    return reference


def max_deviation(env, steps: int, seed: int = 0) -> dict[str, float]:
    """Max |Δqpos|, |Δqvel| of the leg env's physics backend against the C engine over the drop.

    The C engine always runs MuJoCo's default, converged solver budget (100 iterations, 50
    line-search iterations, tolerance 1e-8: what the reference ran), whatever the env's model
    sets, so the number measures what a reduced budget (MJX's, or the fused solver's) costs.
    """
    model = env.mj_model
    qpos, qvel = np.array(DROP_QPOS), np.zeros(3)
    ctrls = drop_torques(steps, model.opt.timestep, seed)
    c_qpos, c_qvel, ncon = c_engine_trajectory(c_engine_reference(model), qpos, qvel, ctrls)
    j_qpos, j_qvel = backend_trajectory(env.physics, qpos, qvel, ctrls)
    return {
        "max_abs_qpos": float(np.max(np.abs(j_qpos - c_qpos))),
        "max_abs_qvel": float(np.max(np.abs(j_qvel - c_qvel))),
        "contact_steps": int(np.sum(ncon > 0)),
        "first_contact_step": int(np.argmax(ncon > 0)) if np.any(ncon > 0) else -1,
    }
