"""The MIT Cheetah leg drop-and-stand task, step for step as the reference (docs/leg.md).

Reference: code_tdpo cleg/src/SimIF.cpp (what `envs/libRollout.so` simulates). One inner step k
(4 kHz; `step` runs `inner_per_outer` of them per action, holding the action):

1. torque delay: d_k = c_{max(k−4, 0)} (the line is pre-filled with the first command);
2. applied torque u_k = sat(y_k, |ω_true(s_k)|): the motor state BEFORE this step's update, the
   noise-free speed of s_k;
3. motor update (y, ẏ)_{k+1}: exact 2nd-order ODE solution with target d_k;
4. ctrl ← u_k; one physics step (mj_step1 + mj_step2: forward at s_k, then Euler to s_{k+1});
5. r(s_k) from the kinematics of s_k (the forward pass of step 4), o(s_k), τ = u_{k−1},
   τ_old = u_{k−2}; pushed into a 3-step delay line;
6. o(s_{k+1}) with noise row noise_index + k, pushed into a 4-step delay line.
After action c_k the agent so gets o(s_{k−3}) and r(s_{k−3}); reset's o(s_0) comes back after
steps 0-3. With observation_delay = 0 (the "easy" variants) the reference builds with
mjstep1_after_mjstep: the reward is r(s_{k+1}) on o(s_{k+1}), undelayed.

The physics backends (`LegConfig.physics`: "fused", "mjx") and the timings behind their settings:
docs/leg.md#physics-backends, docs/performance.md#leg-physics-timings.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

from tdpo_jax.envs.base import scaled_tdpo_defaults
from tdpo_jax.envs.leg import lanes as leg_lanes
from tdpo_jax.envs.leg.config import LegConfig
from tdpo_jax.envs.leg.delay import delay_line, push
from tdpo_jax.envs.leg.fused.physics import FusedPhysics
from tdpo_jax.envs.leg.mjx_physics import MjxPhysics, load_mj_model
from tdpo_jax.envs.leg.motor import MotorState, dyno_saturation, integrate_motor, motor_roots
from tdpo_jax.envs.leg.observation import noise_row, noise_table, observe
from tdpo_jax.envs.leg.reward import RewardInputs, reward_terms, reward_vector, unstable_reward

# reference train.py:56-58: act_x = β = 45 N·m, rew_x = α = 75 (appendix C.9 scaling rule).
ACTION_SCALE, REWARD_SCALE = 45.0, 75.0
# The reference perturbation window, 10 steps at 4 kHz (train.py:74 d1), as a duration.
WINDOW_TIME = 0.0025
PHYSICS_METRICS = (
    "theta_hip", "theta_knee", "omega_hip", "omega_knee", "hip_z", "knee_z", "foot_z",
    "foot_x", "torque_hip", "torque_knee", "ground_force",
)  # fmt: skip


class LegState(NamedTuple):
    """Everything the leg carries between steps (the Brax State's `pipeline_state`)."""

    data: Any  # physics at s_k (mjx.Data or FusedData); derived fields from the pass at s_{k−1}
    motor: MotorState  # (y_k, ẏ_k), [2] each
    torque_buffer: jax.Array  # [Dτ+1, 2] torque commands, oldest first
    obs_buffer: jax.Array  # [Do+1, 4] observations, oldest first
    reward_buffer: jax.Array  # [Dr+1, 1+terms] (reward, terms…), oldest first
    obs_now: jax.Array  # [4] o(s_k), undelayed (what r(s_k) reads)
    torque_prev: jax.Array  # [2] u_{k−1}, applied torque of the previous step
    torque_prev2: jax.Array  # [2] u_{k−2}
    touched: jax.Array  # [] bool, the foot has touched the ground (simplified reward's latch)
    step: jax.Array  # [] int32, inner steps taken, k
    noise_index: jax.Array  # [] int32, the episode's noise-table offset
    stable: jax.Array  # [] bool, no NaN so far (after a NaN the physics freezes)


class Leg(Env):
    """MIT Cheetah leg on a slider, dropped from 0.4-0.8 m, rewarded for standing (docs/leg.md).

    Observation (θ_hip, θ_knee, ω̃_hip, ω̃_knee), action: torque commands (N·m, unclipped).
    `metrics` hold the reward's terms (delayed and averaged exactly like the reward) and, under
    PHYSICS_METRICS, the state s_k that the last applied torque u_k acted on (undelayed).
    """

    def __init__(self, config: LegConfig):
        self.config = config
        self.mj_model = load_mj_model(config)
        backend = FusedPhysics if config.physics == "fused" else MjxPhysics
        self.physics = backend(self.mj_model, config)
        self._noise = jnp.asarray(noise_table() if config.obs_noise else noise_table() * 0.0)
        self._roots = motor_roots(config.motor_period, config.motor_overshoot)
        self._terms = reward_terms(config)

    @classmethod
    def default_config(cls) -> LegConfig:
        return LegConfig()

    @property
    def tdpo_defaults(self) -> dict[str, Any]:
        """Reference TDPO settings (docs/leg.md#tdpo-defaults) carried over to this variant.

        γ = 1 − 1/horizon_ with T = 2·horizon_ (train.py:67-69), i.e. γ = 1 − 2/T: 0.99975 at
        4 kHz (T 8000), 0.99 at 100 Hz (T 200), both an effective horizon of 1 s. The window is
        the reference's 2.5 ms of perturbation in steps, at least 1: at 100 Hz a single 10 ms
        step, the only length for which δ = ε holds exactly (the 2 ms of delays are shorter than
        one step, so a perturbed step already changes the next observation).
        """
        horizon = self.config.episode_outer_steps
        return {
            **scaled_tdpo_defaults(ACTION_SCALE, REWARD_SCALE),
            "horizon": horizon,
            "discount": 1.0 - 2.0 / horizon,
            "num_pairs": 252,
            "window": max(1, round(WINDOW_TIME * self.config.outer_rate)),
            "cg_damping": 2.0,
        }

    @property
    def observation_size(self) -> int:
        return 4

    def lane_model(self):
        """The transition in lane form for `rollout="kernel"` (envs/leg/lanes.py); None with MJX
        physics."""
        return leg_lanes.lane_model(self)

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "mjx" if self.config.physics == "mjx" else "jax"

    def reset(self, rng: jax.Array) -> State:
        """Draws the initial state and noise offset from `rng` (docs/leg.md#initial-states) and
        returns o(s_0)."""
        cfg = self.config
        keys = jax.random.split(rng, 7)
        ranges = (cfg.pos_slider_init, cfg.theta_hip_init, cfg.theta_knee_init,
                  cfg.vel_slider_init, cfg.omega_hip_init, cfg.omega_knee_init)  # fmt: skip
        dtype = jnp.zeros(()).dtype  # float64 under jax_enable_x64, as mjx.make_data
        draws = [jax.random.uniform(k, (), dtype, lo, hi)
                 for k, (lo, hi) in zip(keys[:6], ranges, strict=True)]  # fmt: skip
        noise_index = jax.random.randint(keys[6], (), *cfg.noise_index_range, dtype=jnp.int32)
        data = self.physics.init(jnp.stack(draws[:3]), jnp.stack(draws[3:]))
        obs = self._observe(data, noise_index, jnp.int32(-1))
        zeros2 = jnp.zeros(2, dtype)
        state = LegState(
            data=data,
            motor=MotorState(zeros2, zeros2),
            torque_buffer=delay_line(zeros2, cfg.torque_delay_steps),
            obs_buffer=delay_line(obs, cfg.obs_delay_steps),
            reward_buffer=delay_line(
                jnp.zeros(1 + len(self._terms), dtype), max(cfg.obs_delay_steps - 1, 0)
            ),
            obs_now=obs,
            torque_prev=zeros2,
            torque_prev2=zeros2,
            touched=jnp.zeros((), bool),
            step=jnp.zeros((), jnp.int32),
            noise_index=noise_index,
            stable=jnp.ones((), bool),
        )
        no_reward = jnp.zeros(1 + len(self._terms), dtype)
        metrics = self._metrics(no_reward, self._physics_metrics(data, data, zeros2))
        zero = jnp.zeros((), dtype)
        return State(pipeline_state=state, obs=obs, reward=zero, done=zero, metrics=metrics)

    def step(self, state: State, action: jax.Array) -> State:
        """Applies `action` for `inner_per_outer` inner steps; reward = mean of their rewards."""
        n = self.config.inner_per_outer

        def inner(leg: LegState, _: None) -> tuple[LegState, tuple]:
            return self._inner_step(leg, action)

        if n == 1:
            leg, (rewards, obs, phys) = inner(state.pipeline_state, None)
        else:
            leg, (rewards, obs, phys) = jax.lax.scan(inner, state.pipeline_state, None, length=n)
            rewards, obs = jnp.mean(rewards, axis=0), obs[-1]
            phys = jax.tree.map(lambda x: x[-1], phys)
        done = (leg.step >= self.config.episode_inner_steps).astype(obs.dtype)
        return State(
            pipeline_state=leg,
            obs=obs,
            reward=rewards[0],
            done=done,
            metrics=self._metrics(rewards, phys),
            info=state.info,
        )

    def _inner_step(self, s: LegState, command: jax.Array) -> tuple[LegState, tuple]:
        """One inner step k (module docstring, items 1-6)."""
        cfg, phys = self.config, self.physics
        first = s.step == 0
        torque_buffer, target = push(s.torque_buffer, command.astype(s.obs_now.dtype), first)
        _, omega = phys.joint_state(s.data)
        requested = s.motor.torque if cfg.use_motor_model else target
        applied = cfg.output_torque_scale * dyno_saturation(requested, jnp.abs(omega))
        motor = s.motor
        if cfg.use_motor_model:
            motor = integrate_motor(s.motor, target, cfg.inner_dt, *self._roots)
        stepped = phys.step(s.data, applied, cfg.physics_per_inner)
        stable = s.stable & phys.is_finite(stepped)
        data = phys.freeze_unstable(stable, stepped, s.data)
        obs_next = jnp.where(stable, self._observe(data, s.noise_index, s.step), s.obs_now)
        if cfg.obs_delay_steps > 0:  # separate_mjstep1_mjstep2: r(s_k), force of solve at s_{k−1}
            kin, solved, reward_obs, reward_ok = stepped, s.data, s.obs_now, s.stable
        else:  # mjstep1_after_mjstep: r(s_{k+1}), force of the solve at s_k
            kin, solved = phys.refresh(data), data
            reward_obs, reward_ok = obs_next, stable
        force_z, in_contact = self._foot_force_z(solved, kin)
        touched = s.touched | in_contact
        inputs = self._reward_inputs(kin, reward_obs, s, force_z, touched)
        rewards = jnp.where(
            reward_ok, reward_vector(inputs, cfg), unstable_reward(cfg, applied.dtype)
        )
        reward_buffer, rewards = push(s.reward_buffer, rewards, first)
        obs_buffer, obs = push(s.obs_buffer, obs_next)
        leg = LegState(
            data, motor, torque_buffer, obs_buffer, reward_buffer, obs_next, applied,
            s.torque_prev, touched, s.step + 1, s.noise_index, stable,
        )  # fmt: skip
        return leg, (rewards, obs, self._physics_metrics(s.data, stepped, applied))

    def _observe(self, data: Any, noise_index: jax.Array, step: jax.Array) -> jax.Array:
        noise = noise_row(self._noise, noise_index, step)
        theta, omega = self.physics.joint_state(data)
        return observe(theta, omega, noise, self.config.omega_noise_scale)

    def _foot_force_z(self, solved: Any, collided: Any) -> tuple[jax.Array, jax.Array]:
        """Ground force on the lower leg as the reference's `_get_contact_state` reads it.

        The reference loops over the contacts of the state being rewarded and keeps the LAST
        match (slot order: knee end, then foot end, as MuJoCo's plane-capsule), and reads its
        force with mj_contactForce right after mj_step1, when efc_force still holds the PREVIOUS
        solve. So the activity comes from `collided` (the rewarded state), the force from `solved`.

        Returns:
          (F_z [], in_contact [] bool); F_z = 0 without contact.
        """
        active = self.physics.contact_active(collided)
        force = self.physics.contact_force_z(solved)
        picked = jnp.zeros((), force.dtype)
        for i in range(active.shape[0]):
            picked = jnp.where(active[i], force[i], picked)
        return picked, jnp.any(active)

    def _reward_inputs(
        self, kin: Any, obs: jax.Array, s: LegState, force_z: jax.Array, touched: jax.Array
    ) -> RewardInputs:
        return RewardInputs(
            obs=obs,
            **self.physics.positions(kin),
            torque=s.torque_prev,
            torque_old=s.torque_prev2,
            foot_force_z=force_z,
            touched=touched,
        )

    def _physics_metrics(
        self, before: Any, stepped: Any, applied: jax.Array
    ) -> dict[str, jax.Array]:
        """s_k (qpos/qvel of `before`, kinematics and contact solve of `stepped`) and u_k."""
        theta, omega = self.physics.joint_state(before)
        pos = self.physics.positions(stepped)
        force = self.physics.contact_force_z(stepped)
        values = (theta[0], theta[1], omega[0], omega[1], pos["hip_z"], pos["knee_z"],
                  pos["foot_z"], pos["foot_x"], applied[0], applied[1], jnp.sum(force))  # fmt: skip
        return dict(zip(PHYSICS_METRICS, values, strict=True))

    def _metrics(self, rewards: jax.Array, phys: dict[str, jax.Array]) -> dict[str, jax.Array]:
        dtype = phys["theta_hip"].dtype
        terms = {f"reward/{n}": rewards[1 + i].astype(dtype) for i, n in enumerate(self._terms)}
        return {**terms, **phys}
