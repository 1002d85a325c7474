"""The leg's transition in lane form, for the rollout kernel (`Leg.lane_model`).

The same inner step as `Leg._inner_step` (envs/leg/env.py, items 1-6 of its docstring), on the fused
physics only, with every small vector of the state as a tuple of scalars, so that a block of [B]
lanes steps with elementwise operations (what the Pallas Triton backend compiles). The physics
(`fused.physics.step_lanes`), the motor model, the observation noise and the rewards are the env's
own functions; only the bookkeeping around them (delay lines as tuples, the NaN freeze) is written
again here, because the env's version of it works on arrays and also drives MJX.
tests/algo/test_rollout_kernel.py checks this transition against `Leg.step`, step by step.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from tdpo_jax.envs.base import LaneModel
from tdpo_jax.envs.leg.delay import lanes_of, push_lanes
from tdpo_jax.envs.leg.fused.physics import end_distances, kinematics, resolve_loop, step_lanes
from tdpo_jax.envs.leg.motor import MotorState, dyno_saturation, integrate_motor
from tdpo_jax.envs.leg.reward import RewardInputs, reward_entries, unstable_entries


class LegLanes(NamedTuple):
    """`LegState` with its vectors as tuples (each entry one lane's scalar, or [B] lanes)."""

    qpos: tuple  # (hip height, θ_hip, θ_knee) of s_k
    qvel: tuple
    qacc: tuple  # the last solve's acceleration (the next warm start)
    force_z: tuple  # the last solve's ground force at (knee end, foot end)
    motor_torque: tuple  # y, per joint
    motor_rate: tuple  # ẏ, per joint
    torque_buffer: tuple  # Dτ + 1 slots of (hip, knee) commands, oldest first
    obs_buffer: tuple  # Do + 1 slots of 4 observation entries
    reward_buffer: tuple  # Dr + 1 slots of (reward, terms…)
    obs_now: tuple  # o(s_k), undelayed
    torque_prev: tuple  # u_{k−1}
    torque_prev2: tuple  # u_{k−2}
    touched: jax.Array  # bool
    step: jax.Array  # int32, inner steps taken
    noise_index: jax.Array  # int32
    stable: jax.Array  # bool


def to_lanes(state: Any) -> LegLanes:
    """One lane's Brax `State` of the leg (fused physics) as `LegLanes`."""
    leg = state.pipeline_state
    data = leg.data
    return LegLanes(
        qpos=tuple(data.qpos),
        qvel=tuple(data.qvel),
        qacc=tuple(data.qacc),
        force_z=tuple(data.contact_force_z),
        motor_torque=tuple(leg.motor.torque),
        motor_rate=tuple(leg.motor.torque_rate),
        torque_buffer=lanes_of(leg.torque_buffer),
        obs_buffer=lanes_of(leg.obs_buffer),
        reward_buffer=lanes_of(leg.reward_buffer),
        obs_now=tuple(leg.obs_now),
        torque_prev=tuple(leg.torque_prev),
        torque_prev2=tuple(leg.torque_prev2),
        touched=leg.touched,
        step=leg.step,
        noise_index=leg.noise_index,
        stable=leg.stable,
    )


def lane_model(env: Any) -> LaneModel | None:
    """The leg's `LaneModel`, or None with MJX physics (the kernel runs the fused physics only)."""
    if env.config.physics != "fused":
        return None
    step = functools.partial(_outer_step, env)
    # gpu_default: the kernel with one lane a program ran the reference iteration in 0.154 s
    # against the scan's 0.903 s on an H200, the same update (BENCHMARKS.md, 2026-12-25)
    return LaneModel(to_lanes=to_lanes, step=step, tables=(env._noise,), gpu_default=True)


def _outer_step(env: Any, s: LegLanes, action: tuple, t: Any, tables: tuple) -> tuple:
    """`Leg.step` on lanes: the action held for `inner_per_outer` inner steps, their mean reward."""
    cfg = env.config
    n = cfg.inner_per_outer
    if n == 1:
        s, reward, obs = _inner_step(env, s, action, tables[0])
    else:

        def inner(_, carry):
            state, total, _ = carry
            state, reward, obs = _inner_step(env, state, action, tables[0])
            return state, total + reward, obs

        start = (s, jnp.zeros_like(s.qpos[0]), s.obs_now)
        s, total, obs = jax.lax.fori_loop(0, n, inner, start)
        reward = total / n
    done = s.step >= cfg.episode_inner_steps
    return s, obs, reward, done


def _inner_step(env: Any, s: LegLanes, command: tuple, noise_table: Any) -> tuple:
    """One inner step k (envs/leg/env.py docstring, items 1-6): (state, reward, delayed obs)."""
    cfg, fm = env.config, env.physics.model
    first = s.step == 0
    dtype = s.qpos[0].dtype
    command = tuple(c.astype(dtype) for c in command)
    torque_buffer, target = push_lanes(s.torque_buffer, command, first)
    omega = s.qvel[1:]
    requested = s.motor_torque if cfg.use_motor_model else target
    applied = tuple(
        cfg.output_torque_scale * dyno_saturation(r, jnp.abs(w))
        for r, w in zip(requested, omega, strict=True)
    )
    motor_torque, motor_rate = s.motor_torque, s.motor_rate
    if cfg.use_motor_model:
        per_joint = [
            integrate_motor(MotorState(y, dy), d, cfg.inner_dt, *env._roots)
            for y, dy, d in zip(s.motor_torque, s.motor_rate, target, strict=True)
        ]
        motor_torque = tuple(m.torque for m in per_joint)
        motor_rate = tuple(m.torque_rate for m in per_joint)
    loop = _kernel_loop(cfg.fused_loop)
    qpos, qvel, qacc = s.qpos, s.qvel, s.qacc
    for _ in range(cfg.physics_per_inner):
        stepped = step_lanes(fm, qpos, qvel, qacc, applied, cfg.fused_iterations, loop)
        qpos, qvel, qacc = stepped.qpos, stepped.qvel, stepped.qacc
    finite = [jnp.isfinite(x) for x in (*stepped.qpos, *stepped.qvel, *stepped.qacc)]
    stable = s.stable & functools.reduce(jnp.logical_and, finite)
    qpos, qvel, qacc = (tuple(jnp.where(stable, new, old) for new, old in zip(a, b, strict=True))
                        for a, b in ((stepped.qpos, s.qpos), (stepped.qvel, s.qvel),
                                     (stepped.qacc, s.qacc)))  # fmt: skip
    observed = _observe(cfg, qpos, qvel, noise_table, env._noise.shape[0], s.noise_index, s.step)
    obs_next = tuple(jnp.where(stable, o, now) for o, now in zip(observed, s.obs_now, strict=True))
    if cfg.obs_delay_steps > 0:  # r(s_k), force of the solve at s_{k−1}
        kin, dists, force = stepped.kinematics, stepped.contact_dist, s.force_z
        reward_obs, reward_ok = s.obs_now, s.stable
    else:  # r(s_{k+1}), force of the solve at s_k
        kin = kinematics(fm, qpos)
        dists, force = end_distances(fm, kin), stepped.contact_force_z
        reward_obs, reward_ok = obs_next, stable
    active = tuple(d < 0 for d in dists)
    force_z = jnp.zeros_like(force[0])
    for is_active, f in zip(active, force, strict=True):  # the LAST active end (Leg._foot_force_z)
        force_z = jnp.where(is_active, f, force_z)
    touched = s.touched | functools.reduce(jnp.logical_or, active)
    inputs = RewardInputs(
        obs=reward_obs,
        hip_z=kin.hip_z,
        knee_z=kin.knee[1],
        foot_x=kin.foot[0],
        foot_z=kin.foot[1],
        torque=s.torque_prev,
        torque_old=s.torque_prev2,
        foot_force_z=force_z,
        touched=touched,
    )
    rewards = tuple(
        jnp.where(reward_ok, r, u)
        for r, u in zip(reward_entries(inputs, cfg), unstable_entries(cfg, kin.hip_z), strict=True)
    )
    reward_buffer, rewards = push_lanes(s.reward_buffer, rewards, first)
    obs_buffer, obs = push_lanes(s.obs_buffer, obs_next)
    new = LegLanes(
        qpos, qvel, qacc, stepped.contact_force_z, motor_torque, motor_rate, torque_buffer,
        obs_buffer, reward_buffer, obs_next, applied, s.torque_prev, touched, s.step + 1,
        s.noise_index, stable,
    )  # fmt: skip
    return new, rewards[0], obs


def _observe(cfg, qpos: tuple, qvel: tuple, table: Any, rows: int, noise_index, step) -> tuple:
    """o = (θ_hip, θ_knee, ω̃_hip, ω̃_knee) with the noise row of step k (leg_observation's
    `noise_row`; `rows` is the table's own length: the kernel's copy is padded)."""
    row = jnp.mod(noise_index + step, rows)
    noisy = tuple(
        w + cfg.omega_noise_scale * jnp.minimum(1.0, jnp.abs(w)) * table[row, j]
        for j, w in enumerate(qvel[1:])
    )
    return (qpos[1], qpos[2], *noisy)


def _kernel_loop(fused_loop: str) -> str:
    """The Newton loop in lane form: "auto" is "while" everywhere, since in the kernel the loop
    predicate never leaves the device (the scan path reads it back on a GPU, hence "scan")."""
    return "while" if fused_loop == "auto" else resolve_loop(fused_loop)
