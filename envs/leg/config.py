"""Static settings of the MIT Cheetah leg env: one frozen dataclass (changing a field recompiles).

Defaults are the reference TDPO run's (`envs/agent_interface_options.json` and the build options
of `envs/libRollout.so`, docs/leg.md). The reference's option name is in each field's comment.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

from tdpo_jax.envs.validation import AT_LEAST_ONE, BOUNDS, INTERVAL, NON_NEGATIVE, POSITIVE

FUSED_LOOPS = ("auto", "scan", "scan2", "scan3", "while", "unrolled")
# The full knee constraint range, also the knee's initial-state range (docs/leg.md#initial-states).
KNEE_RANGE = (-2.705260340591211, -0.6108652381980153)


@dataclasses.dataclass(frozen=True)
class LegConfig:
    """Settings of `tdpo_jax.envs.leg.env.Leg`. Rates in Hz, times in s, angles in rad."""

    # --- rates and episode (docs/leg.md#rates-episode-and-termination) ---
    inner_rate: int = 4000  # reference: inner_loop_rate; motor/delay/reward rate
    outer_rate: int = 4000  # reference: outer_loop_rate; one action per outer step
    physics_timestep: float = 0.00025  # reference: physics_timestep (mj opt.timestep)
    episode_time: float = 2.0  # reference: time_before_reset; done after this much time
    # --- delays (docs/leg.md#step-order-and-delays), in seconds, rounded to inner steps ---
    torque_delay: float = 0.001  # reference: torque_delay
    observation_delay: float = 0.001  # reference: observation_delay (reward delay is 1 less)
    # --- actuator (docs/leg.md#motor-model) ---
    use_motor_model: bool = True  # reference: use_motor_model (2nd-order response)
    motor_period: float = 0.0014  # step-response period of the motor model
    motor_overshoot: float = 0.3  # step-response overshoot of the motor model
    output_torque_scale: float = 1.0  # reference: output_torque_scale
    # --- observation (docs/leg.md#observation-and-sensor-noise) ---
    obs_noise: bool = True  # reference: do_obs_noise
    omega_noise_scale: float = 1.0  # reference: omega_noise_scale
    # --- reward (docs/leg.md#dense-reward, #simplified-reward) ---
    reward: str = "dense"  # reference: stand_reward; "dense" (TDPO) or "simplified"
    torque_smoothness_coeff: float = 2000.0  # reference: torque_smoothness_coeff
    posture_height: float = 0.1  # reference: posture_height
    constraint_penalty: float = 100.0  # reference: constraint_penalty (replaces the reward)
    omega_maxabs: float = 100.0  # reference: omega_hip_maxabs = omega_knee_maxabs
    theta_hip_bounds: tuple[float, float] = (-3.9269908169872414, 1.5707963267948966)
    theta_knee_bounds: tuple[float, float] = KNEE_RANGE  # reference: theta_knee_bounds
    hip_minimum_z: float = 0.05  # reference: hip_minimum_z
    knee_minimum_z: float = 0.02  # reference: knee_minimum_z
    # --- initial-state distribution (docs/leg.md#initial-states) ---
    # uniform on [lo, hi]; lo == hi fixes the value
    theta_hip_init: tuple[float, float] = (-math.pi, math.pi / 6)  # reference: theta_hip_init
    theta_knee_init: tuple[float, float] = KNEE_RANGE  # reference: theta_knee_init
    omega_hip_init: tuple[float, float] = (0.0, 0.0)  # reference: omega_hip_init
    omega_knee_init: tuple[float, float] = (0.0, 0.0)  # reference: omega_knee_init
    pos_slider_init: tuple[float, float] = (0.4, 0.8)  # reference: pos_slider_init (hip height)
    vel_slider_init: tuple[float, float] = (0.0, 0.0)  # reference: vel_slider_init
    noise_index_range: tuple[int, int] = (0, 400)  # randint [lo, hi) (binding.py noise_index)
    # --- physics, contact and solver ---
    # "fused": our straight-line JAX physics of this model (envs/leg/fused/physics.py, the default);
    # "mjx": MuJoCo MJX, the oracle it is tested against (same model, same results)
    physics: str = "fused"
    ground_contact: str = "compliant"  # reference: ground_contact_type (compliant_v2)
    # fused physics: Newton iterations per step, each with an exact line search (no early exit);
    # 6 converge from a cold start on all of 10,000 random contact states (5 miss 8 of them)
    fused_iterations: int = 6
    # fused physics: how the Newton iterations run (envs/leg/fused/solver.py `solve`): "scan"
    # all of them in a fori_loop ("scan2"/"scan3": 2/3 written out per trip), "while" until
    # converged, "unrolled" written out; "auto" is "while" on a CPU and "scan3" on an
    # accelerator (where a loop predicate is read back and every loop trip costs launches)
    fused_loop: str = "auto"
    # MJX (physics="mjx") solver budget; docs/performance.md#leg-physics-timings says why.
    solver_iterations: int = 8  # mj opt.iterations (MuJoCo default 100)
    solver_ls_iterations: int = 4  # mj opt.ls_iterations (MuJoCo default 50)
    solver_tolerance: float = 1e-8  # mj opt.tolerance (MuJoCo default 1e-8)
    # "while": mjx.step's early-exit solver loop; "fixed": always the whole budget, with no
    # data-dependent loop (envs/leg/mjx_solver.py says why that can be faster on a GPU)
    solver_loop: str = "while"

    RANGES: ClassVar[dict[str, tuple[Any, str]]] = {
        "inner_rate": AT_LEAST_ONE,
        "outer_rate": AT_LEAST_ONE,
        "physics_timestep": POSITIVE,
        "episode_time": POSITIVE,
        "torque_delay": NON_NEGATIVE,
        "observation_delay": NON_NEGATIVE,
        "motor_period": POSITIVE,
        "motor_overshoot": (lambda v: 0 < v < 1, "0 < motor_overshoot < 1"),
        "output_torque_scale": NON_NEGATIVE,
        "omega_noise_scale": NON_NEGATIVE,
        "torque_smoothness_coeff": NON_NEGATIVE,
        "constraint_penalty": NON_NEGATIVE,
        "omega_maxabs": POSITIVE,
        "theta_hip_bounds": BOUNDS,
        "theta_knee_bounds": BOUNDS,
        "theta_hip_init": INTERVAL,
        "theta_knee_init": INTERVAL,
        "omega_hip_init": INTERVAL,
        "omega_knee_init": INTERVAL,
        "pos_slider_init": INTERVAL,
        "vel_slider_init": INTERVAL,
        "noise_index_range": (lambda v: 0 <= v[0] < v[1], "(lo, hi) with 0 ≤ lo < hi"),
        "solver_iterations": AT_LEAST_ONE,
        "solver_ls_iterations": AT_LEAST_ONE,
        "solver_tolerance": NON_NEGATIVE,
    }

    def check_consistency(self) -> None:
        """After the ranges (`tdpo_jax.envs.validation`): more than one inner step per physics
        step would be rounded to one physics step per inner step, silently changing the physics."""
        if self.physics_timestep > 1.0 / self.inner_rate * (1 + 1e-9):
            raise ValueError(
                f"invalid physics_timestep={self.physics_timestep!r}; valid: "
                f"0 < physics_timestep ≤ 1/inner_rate = {1.0 / self.inner_rate!r}"
            )

    def __post_init__(self):
        if self.reward not in ("dense", "simplified"):
            raise ValueError(f"reward must be 'dense' or 'simplified', got {self.reward!r}")
        if self.ground_contact not in CONTACT_PARAMS:
            raise ValueError(
                f"ground_contact must be one of {sorted(CONTACT_PARAMS)}, "
                f"got {self.ground_contact!r}"
            )
        if self.physics not in ("fused", "mjx"):
            raise ValueError(f"physics must be 'fused' or 'mjx', got {self.physics!r}")
        if not isinstance(self.fused_iterations, int) or self.fused_iterations < 1:
            raise ValueError(
                f"fused_iterations must be an integer ≥ 1, got {self.fused_iterations!r}"
            )
        if self.fused_loop not in FUSED_LOOPS:
            raise ValueError(f"fused_loop must be one of {FUSED_LOOPS}, got {self.fused_loop!r}")
        if self.solver_loop not in ("while", "fixed"):
            raise ValueError(f"solver_loop must be 'while' or 'fixed', got {self.solver_loop!r}")
        if self.inner_rate % self.outer_rate:
            raise ValueError("inner_rate must be an integer multiple of outer_rate")

    @property
    def inner_dt(self) -> float:
        """Duration of one inner (motor, delay, reward) step."""
        return 1.0 / self.inner_rate

    @property
    def inner_per_outer(self) -> int:
        """Inner steps per action (reference: inner_loops_per_outer_loop)."""
        return self.inner_rate // self.outer_rate

    @property
    def physics_per_inner(self) -> int:
        """Physics steps per inner step (reference: physics_loops_per_inner_loop)."""
        return max(1, round(self.inner_dt / self.physics_timestep))

    @property
    def torque_delay_steps(self) -> int:
        return round(self.torque_delay * self.inner_rate)

    @property
    def obs_delay_steps(self) -> int:
        return round(self.observation_delay * self.inner_rate)

    @property
    def episode_inner_steps(self) -> int:
        """Inner steps per episode (reference: done_inner_steps)."""
        return round(self.episode_time * self.inner_rate)

    @property
    def episode_outer_steps(self) -> int:
        """Actions per episode, T."""
        return self.episode_inner_steps // self.inner_per_outer


# Ground-contact pair parameters that SimIF.cpp:1008-1027 writes over the XML's at load time.
CONTACT_PARAMS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    # compliant_v2 ("chad" compliant), the reference TDPO setting
    "compliant": ((0.015, 0.24), (0.010, 0.950, 0.001, 0.5, 9.0)),
    # compliant_v1 (legacy): the values written in the reference XML; MuJoCo 2.0 defaults
    # for the last two solimp entries
    "compliant_v1": ((0.015, 0.18), (0.010, 0.950, 0.001, 0.5, 2.0)),
    "noncompliant": ((0.002, 1.0), (0.9, 0.95, 0.001, 0.5, 2.0)),
}
