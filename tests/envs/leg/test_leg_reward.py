"""The leg's rewards against hand-computed values on constructed states
(docs/leg.md#dense-reward)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax.envs.leg.config import LegConfig
from tdpo_jax.envs.leg.reward import (
    DENSE_TERMS,
    SIMPLIFIED_TERMS,
    RewardInputs,
    dense_reward,
    simplified_reward,
    unstable_reward,
)

DENSE = LegConfig()
SIMPLIFIED = LegConfig(reward="simplified")


def inputs(**changes) -> RewardInputs:
    """A valid standing-ish state: no constraint violated."""
    base = dict(
        obs=jnp.array([-0.5, -2.2, 0.3, -0.4]),
        hip_z=jnp.array(0.13),
        knee_z=jnp.array(0.06),
        foot_x=jnp.array(0.01),
        foot_z=jnp.array(0.005),
        torque=jnp.array([0.2, 1.1]),
        torque_old=jnp.array([0.25, 1.0]),
        foot_force_z=jnp.array(6.0),
        touched=jnp.array(True),
    )
    base.update({k: jnp.asarray(v) for k, v in changes.items()})
    return RewardInputs(**base)


def test_dense_terms_by_hand(x64):
    out = np.asarray(dense_reward(inputs(), DENSE))
    smooth = -2000.0 * ((0.2 - 0.25) ** 2 + (1.1 - 1.0) ** 2)  # −25
    foot_x = -1000.0 * 0.01**2  # −0.1
    posture = -100.0 * ((0.13 - 0.005) - 0.1) ** 2  # −0.0625
    torque = -1e-4 * (0.2**2 + 1.1**2)
    velocity = -0.1 * (0.3**2 + 0.4**2)  # −0.025
    expected = [smooth, foot_x, posture, torque, velocity, 0.0]
    assert len(out) == 1 + len(DENSE_TERMS)
    np.testing.assert_allclose(out[1:], expected, rtol=1e-12, atol=1e-15)
    assert out[0] == pytest.approx(sum(expected), rel=1e-12)


@pytest.mark.parametrize(
    "change",
    [
        {"obs": [-0.5, -2.2, 100.01, 0.0]},  # |ω̃_h| > 100 (the NOISY ω̃ is what is checked)
        {"obs": [-0.5, -2.2, 0.0, -100.01]},  # |ω̃_k| > 100
        {"obs": [-3.93, -2.2, 0.0, 0.0]},  # θ_h < −225°
        {"obs": [1.5709, -2.2, 0.0, 0.0]},  # θ_h > 90°
        {"obs": [-0.5, -2.706, 0.0, 0.0]},  # θ_k < −155°
        {"obs": [-0.5, -0.61, 0.0, 0.0]},  # θ_k > −35°
        {"hip_z": 0.0499},
        {"knee_z": 0.0199},
    ],
)
def test_each_violated_constraint_gives_exactly_minus_100(x64, change):
    # a huge torque jump would cost −2e4 if it were added: the penalty REPLACES the reward
    out = np.asarray(dense_reward(inputs(torque=[5.0, -5.0], **change), DENSE))
    assert out[0] == -100.0
    np.testing.assert_array_equal(out[1:-1], 0.0)
    assert out[-1] == -100.0


def test_constraint_bounds_are_open_where_the_reference_is_strict(x64):
    # the reference tests strict inequalities: values exactly on a bound are not violations
    on_bounds = inputs(obs=[1.5707963267948966, -0.6108652381980153, 100.0, -100.0])
    assert np.asarray(dense_reward(on_bounds, DENSE))[-1] == 0.0
    assert np.asarray(dense_reward(inputs(hip_z=0.05, knee_z=0.02), DENSE))[-1] == 0.0


def test_simplified_terms_by_hand(x64):
    out = np.asarray(simplified_reward(inputs(), SIMPLIFIED))
    posture = -abs(-0.5 + math.pi / 4) - abs(-2.2 + math.pi / 2)
    velocity = -0.08 * (0.3 + 0.4)
    foot_x = -10.0 * 0.01  # knee_z = 0.06 < 0.2
    ground = 0.5 * (6.0 - 7.6)
    foot_z, knee_z = -10.0 * 0.005, -15.0 * abs(0.06 - 0.1)
    expected = [posture, velocity, foot_x, ground, foot_z, knee_z, 0.0]
    assert len(out) == 1 + len(SIMPLIFIED_TERMS)
    np.testing.assert_allclose(out[1:], expected, rtol=1e-12)
    assert out[0] == pytest.approx(sum(expected), rel=1e-12)


def test_simplified_contact_terms_need_the_latch_and_foot_x_needs_a_low_knee(x64):
    out = np.asarray(simplified_reward(inputs(touched=False, knee_z=0.25), SIMPLIFIED))
    np.testing.assert_array_equal(out[3:7], 0.0)  # foot_x, ground_force, foot/knee height
    # a ground force above 7.6 N costs nothing; no constraint penalty in this variant
    out = np.asarray(simplified_reward(inputs(foot_force_z=9.0, hip_z=0.0), SIMPLIFIED))
    assert out[4] == 0.0 and out[-1] == 0.0


def test_unstable_reward_is_the_flat_penalty(x64):
    for config in (DENSE, SIMPLIFIED):
        out = np.asarray(unstable_reward(config, jnp.float64))
        assert out[0] == -100.0 and out[-1] == -100.0 and np.all(out[1:-1] == 0.0)
