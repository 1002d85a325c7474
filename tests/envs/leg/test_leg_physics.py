"""Physics sanity of the leg (docs/leg.md#model), on both backends: free fall, impact, rest, force.

One float64 run of 2 s (8000 steps) under zero joint torque from two drops, recorded once per
physics backend (MJX and the fused physics): a straight leg (θ_hip = −90°, θ_knee = 0), which lands
on its foot and stands, and a bent one, which collapses at impact. The links' centres of mass lie on
the joint axes (docs/leg.md#model), so gravity exerts no joint torque and the joints stay (nearly)
still until the foot touches the ground.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax import envs

G, STEPS, DT = 9.81, 8000, 2.5e-4
STRAIGHT, BENT = (0.4, -np.pi / 2, 0.0), (0.4, -np.pi / 2 + 0.4, -1.0)
SLIDER_FRICTIONLOSS, SLIDER_DAMPING = 0.55, 0.55  # docs/leg.md#model, joint `slider`


@pytest.fixture(scope="module", params=["mjx", "fused"])
def drop(request):
    """(env, recording): per step qpos, qvel, summed ground force, contact flag, site heights."""
    with jax.enable_x64(True):
        env = envs.make("leg", physics=request.param)
        phys = env.physics

        def run(qpos):
            data = phys.init(qpos, jnp.zeros(3))

            def step(d, _):
                d = phys.step(d, jnp.zeros(2), 1)  # d's kinematics and contacts are of its start
                force = jnp.sum(phys.contact_force_z(d))
                pos = phys.positions(d)
                sites = jnp.stack([pos["hip_z"], pos["foot_z"]])
                contact = jnp.any(phys.contact_active(d))
                return d, (d.qpos, d.qvel, force, contact, sites)

            return jax.lax.scan(step, data, None, length=STEPS)[1]

        rec = jax.jit(jax.vmap(run))(jnp.array([STRAIGHT, BENT]))
        names = ("qpos", "qvel", "force", "contact", "sites")
        yield env, dict(zip(names, map(np.asarray, rec), strict=True))


def test_moving_mass_and_weight_match_the_spec(drop):
    env, _ = drop
    assert env.mj_model.body_mass.sum() == pytest.approx(0.8205, abs=1e-9)
    assert env.mj_model.body_mass.sum() * G == pytest.approx(8.05, abs=5e-3)


@pytest.mark.parametrize("case", [0, 1])
def test_free_fall_is_gravity_less_the_slider_friction_and_damping(drop, case):
    env, rec = drop
    mass = env.mj_model.body_mass.sum()
    first = int(np.argmax(rec["contact"][case]))
    assert 500 < first < 1000  # the foot lands after ≈0.15-0.2 s: a real fall, then contact
    v = rec["qvel"][case, : first - 5, 0]
    accel = np.diff(v) / DT
    # Coulomb friction loss (MuJoCo's soft version: ≤ 0.55 N, ≈ 0.55 N while sliding) and viscous
    # damping oppose the fall: M z̈ = −M g + 0.55 + 0.55 |ż|. Nothing else acts before contact.
    expected = -G + (SLIDER_FRICTIONLOSS + SLIDER_DAMPING * np.abs(v[:-1])) / mass
    np.testing.assert_allclose(accel, expected, atol=1e-2)
    assert np.all(v[1:] < v[:-1])  # still accelerating downwards
    # the joints barely move in free fall: gravity exerts no joint torque (the COMs are on the
    # joint axes); only the slider's friction, decelerating the base, swings the knee's mass
    assert np.abs(rec["qvel"][case, : first - 5, 1:]).max() < 1e-2


def test_zero_torque_comes_to_rest_on_the_ground_without_nan(drop):
    _, rec = drop
    assert np.all(np.isfinite(rec["qpos"])) and np.all(np.isfinite(rec["qvel"]))
    # the straight leg stands on its foot: at rest, the hip 0.28 m above the (slightly sunk) foot
    assert np.abs(rec["qvel"][0, -1]).max() < 1e-3
    hip_z, foot_z = rec["sites"][0, -1]
    assert foot_z == pytest.approx(0.005, abs=2e-3)  # the capsule's end sphere (radius 5 mm)
    assert hip_z - foot_z == pytest.approx(0.28, abs=1e-6)
    # the bent leg collapses at impact and ends (nearly) still with its lower leg on the ground
    assert np.abs(rec["qvel"][1, -1]).max() < 0.2
    assert rec["contact"][1, -500:].all()
    assert np.abs(rec["qvel"][1, :1000]).max() > 1.0  # the impact was violent


@pytest.mark.parametrize("case", [0, 1])
def test_ground_reaction_at_rest_is_the_weight_less_the_slider_friction(drop, case):
    env, rec = drop
    weight = env.mj_model.body_mass.sum() * G
    force = rec["force"][case, -200:]
    # the ground carries the weight up to the static friction loss that the slider can hold
    assert np.all(force <= weight + 5e-3)
    assert np.all(force >= weight - SLIDER_FRICTIONLOSS - 5e-3)
    assert np.ptp(force) < 1e-2  # at rest: steady
