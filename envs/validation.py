"""Validation of every env's config: field types from the config dataclass's annotations
(`tdpo_jax.fields`), plus a small table of ranges per config class, checked by `envs.make`.

A wrong type (`episode_length=2.5`, `dt='abc'`), a non-finite float (`dt=inf`) or an out-of-range
value (`dt=-0.05`, which would integrate backwards in time) is one clear error naming the env,
the field, the value and what is valid. String choices (`reward`, `ground_contact`, …) are the
config's own `__post_init__` checks; a config class without an entry here gets the type checks.
"""

from __future__ import annotations

from typing import Any

from tdpo_jax.fields import check_dataclass, check_ranges

_POSITIVE = (lambda v: v > 0, "a finite number > 0")
_NON_NEGATIVE = (lambda v: v >= 0, "a finite number ≥ 0")
_AT_LEAST_ONE = (lambda v: v >= 1, "an integer ≥ 1")
_DISCOUNT = (lambda v: 0 < v < 1, "0 < discount < 1")
_INTERVAL = (lambda v: v[0] <= v[1], "(lo, hi) with lo ≤ hi")
_BOUNDS = (lambda v: v[0] < v[1], "(lo, hi) with lo < hi")

_PENDULUM_COMMON = {
    "dt": _POSITIVE,
    "episode_length": _AT_LEAST_ONE,
    "max_torque": _POSITIVE,
    "max_speed": _POSITIVE,
    "m": _POSITIVE,
    "l": _POSITIVE,
    "init_angle": _NON_NEGATIVE,
    "init_speed": _NON_NEGATIVE,
    "discount": _DISCOUNT,
}

# Config class name → field → (check, what is valid). Keyed by name so that listing the ranges
# imports no env module (the leg's imports MuJoCo).
RANGES: dict[str, dict[str, tuple[Any, str]]] = {
    "PendulumConfig": {
        **_PENDULUM_COMMON,
        "reward_every": _AT_LEAST_ONE,
        "payment_discount": (lambda v: 0 < v <= 1, "0 < payment_discount ≤ 1"),
        "action_delay": (lambda v: v >= 0, "an integer ≥ 0"),
    },
    "NLRPendulumConfig": {
        **_PENDULUM_COMMON,
        "episode_length": (lambda v: v >= 2, "an integer ≥ 2 (the reward is a spectrum)"),
        "T_des": _POSITIVE,
        "amplitude_std_target": _POSITIVE,
    },
    "LegConfig": {
        "inner_rate": _AT_LEAST_ONE,
        "outer_rate": _AT_LEAST_ONE,
        "physics_timestep": _POSITIVE,
        "episode_time": _POSITIVE,
        "torque_delay": _NON_NEGATIVE,
        "observation_delay": _NON_NEGATIVE,
        "motor_period": _POSITIVE,
        "motor_overshoot": (lambda v: 0 < v < 1, "0 < motor_overshoot < 1"),
        "output_torque_scale": _NON_NEGATIVE,
        "omega_noise_scale": _NON_NEGATIVE,
        "torque_smoothness_coeff": _NON_NEGATIVE,
        "constraint_penalty": _NON_NEGATIVE,
        "omega_maxabs": _POSITIVE,
        "theta_hip_bounds": _BOUNDS,
        "theta_knee_bounds": _BOUNDS,
        "theta_hip_init": _INTERVAL,
        "theta_knee_init": _INTERVAL,
        "omega_hip_init": _INTERVAL,
        "omega_knee_init": _INTERVAL,
        "pos_slider_init": _INTERVAL,
        "vel_slider_init": _INTERVAL,
        "noise_index_range": (lambda v: 0 <= v[0] < v[1], "(lo, hi) with 0 ≤ lo < hi"),
        "solver_iterations": _AT_LEAST_ONE,
        "solver_ls_iterations": _AT_LEAST_ONE,
        "solver_tolerance": _NON_NEGATIVE,
    },
}


def validate_env_config(config: Any, env_name: str = "env") -> Any:
    """`config` with its field types checked (and ints given for floats made floats), then its
    ranges; raises ValueError `env <name>: invalid <field>=<value>; valid: <what>`."""
    try:
        config = check_dataclass(config)
        check_ranges(config, RANGES.get(type(config).__name__, {}))
        if type(config).__name__ == "LegConfig":
            _check_leg_timestep(config)
    except ValueError as error:
        raise ValueError(f"env {env_name}: {error}") from None
    return config


def _check_leg_timestep(config: Any) -> None:
    # More than one inner step per physics step would be rounded to one physics step per inner
    # step, silently changing the physics.
    if config.physics_timestep > 1.0 / config.inner_rate * (1 + 1e-9):
        raise ValueError(
            f"invalid physics_timestep={config.physics_timestep!r}; valid: "
            f"0 < physics_timestep ≤ 1/inner_rate = {1.0 / config.inner_rate!r}"
        )
