"""The leg's motor model and dyno saturation against the reference's numbers
(docs/leg.md#motor-model)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax.envs.leg.motor import (
    MotorState,
    dyno_saturation,
    integrate_motor,
    motor_roots,
)

# The reference's check table (docs/leg.md#dyno-saturation; its values, not our output):
# rows |ω| in rad/s, columns the commanded torque; the last column is "≥ 10" (checked at 10, 20).
TABLE_OMEGA = [0.0, 20.0, 30.0, 40.0]
TABLE_TORQUE = [0.0, 0.5, 1.0, 2.0, 5.0, 8.0, 10.0]
TABLE = [
    [-0.248, 0.299, 0.833, 1.869, 4.814, 7.673, 9.402],
    [0.014, 0.490, 0.954, 1.849, 4.362, 6.738, 8.131],
    [-0.030, 0.411, 0.839, 1.663, 3.960, 5.312, 5.312],
    [-0.192, 0.213, 0.606, 1.361, 1.855, 1.855, 1.855],
]
# defs.hpp motor_root_real / motor_root_imag
REFERENCE_ROOTS = (-1606.059046034205, 4190.778464532961)


def test_roots_from_period_and_overshoot(x64):
    sigma, beta = motor_roots(0.0014, 0.3)
    assert sigma == pytest.approx(REFERENCE_ROOTS[0], rel=1e-12)
    assert beta == pytest.approx(REFERENCE_ROOTS[1], rel=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_saturation_reproduces_every_cell_of_the_check_table(x64, sign):
    omega = np.array(TABLE_OMEGA)[:, None] * np.ones((1, len(TABLE_TORQUE)))
    torque = sign * np.array(TABLE_TORQUE)[None, :] * np.ones((len(TABLE_OMEGA), 1))
    # the ω sign must not matter (the model reads |ω|): flip it on alternate rows
    omega = omega * np.where(np.arange(len(TABLE_OMEGA)) % 2, -1.0, 1.0)[:, None]
    out = np.asarray(dyno_saturation(jnp.asarray(torque), jnp.abs(jnp.asarray(omega))))
    expected = np.array(TABLE)
    # τ = 0 counts as positive: its cell keeps the table's sign for either sweep direction
    expected_signed = np.where(torque == 0.0, expected, sign * expected)
    np.testing.assert_allclose(out, expected_signed, atol=1e-3, rtol=0)
    # "≥ 10": beyond the command limit the output no longer grows
    far = dyno_saturation(jnp.full(4, sign * 20.0), jnp.asarray(TABLE_OMEGA))
    np.testing.assert_allclose(np.asarray(far), sign * expected[:, -1], atol=1e-3)


def test_saturation_is_discontinuous_at_zero_and_vanishes_at_high_speed(x64):
    small = dyno_saturation(jnp.array([1e-9, -1e-9, 0.0, -0.0]), jnp.zeros(4))
    np.testing.assert_allclose(small, [-0.248090029, 0.248090029, -0.248090029, -0.248090029])
    # cmd_max reaches 0 at |ω| ≈ 46 rad/s: a large command then gives only the rpm terms
    rpm = 223.06583865964922 * 47.0
    residual = -0.248090029 + 1.11332764e-4 * rpm - 1.17675521e-08 * rpm**2
    np.testing.assert_allclose(dyno_saturation(jnp.array(9.0), jnp.array(47.0)), residual)


def test_exact_solution_matches_a_fine_numerical_integration(x64):
    sigma, beta = motor_roots(0.0014, 0.3)
    a, b = -2.0 * sigma, sigma**2 + beta**2  # ÿ + a ẏ + b (y − d) = 0
    y0, ydot0, target, dt = (
        np.array([0.3, -1.0]),
        np.array([50.0, -20.0]),
        np.array([2.0, 1.5]),
        2.5e-4,
    )

    def rhs(x):
        return np.concatenate([x[2:], -a * x[2:] - b * (x[:2] - target)])

    x, n = np.concatenate([y0, ydot0]), 4000
    h = dt / n
    for _ in range(n):  # classical RK4
        k1 = rhs(x)
        k2 = rhs(x + h / 2 * k1)
        k3 = rhs(x + h / 2 * k2)
        k4 = rhs(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    out = integrate_motor(MotorState(jnp.asarray(y0), jnp.asarray(ydot0)), target, dt, sigma, beta)
    np.testing.assert_allclose(out.torque, x[:2], rtol=1e-10)
    np.testing.assert_allclose(out.torque_rate, x[2:], rtol=1e-9)


def test_step_response_overshoots_by_the_configured_fraction(x64):
    sigma, beta = motor_roots(0.0014, 0.3)
    state = MotorState(jnp.zeros(1), jnp.zeros(1))
    dt, peak = 1e-5, 0.0
    step = jax.jit(lambda s: integrate_motor(s, jnp.ones(1), dt, sigma, beta))
    for _ in range(int(0.0014 / dt)):
        state = step(state)
        peak = max(peak, float(state.torque[0]))
    assert peak == pytest.approx(1.3, abs=1e-4)
