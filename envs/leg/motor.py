"""The leg's actuator: a 2nd-order motor response and the "dyno" torque-speed saturation
(docs/leg.md#motor-model).

Reference: code_tdpo cleg/src/SimIF.cpp:135-191 (`solve_motor_ode`, `dyno_motor_model`), Python
envs/leg.py:101-137, 266-318. Everything here is per joint and broadcasts over [..., 2].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

# reference defs.hpp: rpm_per_omega = 23.3594 (gear ratio) · 60 / (2π).
RPM_PER_OMEGA = 223.06583865964922
# k50(|τ|): commanded torque → dyno command units (fcn_k50_co_0..2).
K50_COEFFS = (0.3518, -1.677, 186.0537)
MAX_CMD = 2000.0  # max_cmd_dyno
RPM_FOR_MAX_CMD = 4830.0  # rpm_for_max_cmd_dyno
CMD_PER_RPM_SLOPE = -0.368  # cmd_per_rpm_slope_dyno
# τ_out = c0 + c1·cmd + c2·rpm + c3·cmd² + c4·cmd·rpm + c5·rpm² (model_coeff_dyno_0..5).
DYNO_COEFFS = (
    -2.48090029e-01,
    5.95753139e-03,
    1.11332764e-04,
    -5.66257261e-07,
    -1.71874239e-07,
    -1.17675521e-08,
)


class MotorState(NamedTuple):
    """State (y, ẏ) of the motor's 2nd-order response; zero at reset."""

    torque: jax.Array  # [2] y, the motor's torque before saturation (N·m)
    torque_rate: jax.Array  # [2] ẏ (N·m/s)


def motor_roots(period: float, overshoot: float) -> tuple[float, float]:
    """Complex roots σ ± iβ of ÿ + 2ζω₀ẏ + ω₀²y from the step response's period and overshoot.

    ω₀ = 2π/period and ζ = −ln(os)/√(π² + ln²(os)); the reference's (period 1.4 ms, overshoot
    0.3) give σ = −1606.059046, β = 4190.778465 (defs.hpp motor_root_real/imag).

    Args:
      period: oscillation period of the step response in seconds.
      overshoot: fractional overshoot of the step response, in (0, 1).
    Returns:
      (σ, β) with σ < 0 < β.
    """
    omega0 = 2.0 * math.pi / period
    log_os = math.log(overshoot)
    zeta = -log_os / math.sqrt(math.pi**2 + log_os**2)
    return -zeta * omega0, omega0 * math.sqrt(1.0 - zeta**2)


def integrate_motor(
    state: MotorState, target: jax.Array, dt: float, sigma: float, beta: float
) -> MotorState:
    """Exact solution of ÿ + 2ζω₀ẏ + ω₀²(y − d) = 0 over dt, with d held constant.

    With x = y − d, c₁ = x₀, c₂ = (ẏ₀ − c₁σ)/β:
    y(t) = e^{σt}(c₁ cos βt + c₂ sin βt) + d and
    ẏ(t) = e^{σt}(c₁(σ cos βt − β sin βt) + c₂(σ sin βt + β cos βt)).

    Args:
      state: (y₀, ẏ₀), each [..., 2].
      target: d, the delayed torque command, [..., 2].
      dt: integration time (one inner step).
      sigma, beta: the roots from `motor_roots`.
    Returns:
      (y(dt), ẏ(dt)).
    """
    c1 = state.torque - target
    c2 = (state.torque_rate - c1 * sigma) / beta
    decay = math.exp(sigma * dt)
    cos, sin = math.cos(beta * dt), math.sin(beta * dt)
    torque = decay * (c1 * cos + c2 * sin) + target
    rate = decay * (c1 * (sigma * cos - beta * sin) + c2 * (sigma * sin + beta * cos))
    return MotorState(torque=torque, torque_rate=rate)


def dyno_saturation(torque: jax.Array, abs_omega: jax.Array) -> jax.Array:
    """Torque the motor delivers for a requested `torque` at joint speed |ω| (dyno fit).

    The fit is evaluated on |τ| and negated iff τ < 0, so τ = 0 counts as positive and gives
    −0.248 N·m: the model is discontinuous at 0 (as the reference; do not "fix" it). The limit
    falls from ≈9.40 N·m at rest to 0 command at |ω| ≈ 46 rad/s.

    Args:
      torque: requested torque τ (the motor state y), [..., 2].
      abs_omega: |ω|, the true (noise-free) joint speed, [..., 2].
    Returns:
      The applied torque, same shape.
    """
    rpm = RPM_PER_OMEGA * abs_omega
    mag = jnp.abs(torque)
    a3, a2, a1 = K50_COEFFS
    cmd = mag * (mag * (mag * a3 + a2) + a1)
    drop = jnp.minimum(CMD_PER_RPM_SLOPE * (rpm - RPM_FOR_MAX_CMD), 0.0)
    cmd_max = jnp.maximum(MAX_CMD + drop, 0.0)
    cmd = jnp.minimum(cmd, cmd_max)
    c0, c1, c2, c3, c4, c5 = DYNO_COEFFS
    out = c0 + c1 * cmd + c2 * rpm + c3 * cmd * cmd + c4 * cmd * rpm + c5 * rpm * rpm
    return jnp.where(torque < 0, -out, out)
