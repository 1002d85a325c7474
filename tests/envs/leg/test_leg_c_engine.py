"""The leg's physics (MJX and the fused physics) against MuJoCo's C engine on the same model
(docs/leg.md#how-the-physics-is-checked).

Open-loop torque sequences (`leg_c_engine.drop_torques`) from a 0.45 m drop: ≈0.2 s of free fall,
the ground impact, then the leg swinging and sliding on the ground for most of the remaining
time. The C engine runs MuJoCo's default, converged solver budget (what the reference ran); the
env's backend runs its own budget (`LegConfig.solver_*` for MJX, `fused_iterations` for the fused
physics), so this also checks the reduced defaults.
Float64. Tolerance: qpos within 1e-6 (m or rad) and qvel within 1e-4 over 4000 steps (1 s):
where both engines converge they agree to ~1e-9, and the contact-rich trajectory amplifies
round-off to at most ~1e-6 by 8000 steps (experiments/results/validate_leg.json).
"""

import pytest
from support.leg_c_engine import max_deviation

from tdpo_jax import envs

STEPS = 4000
QPOS_TOL, QVEL_TOL = 1e-6, 1e-4


@pytest.mark.parametrize(
    ("seed", "options"),
    [
        (0, {"physics": "mjx", "solver_loop": "while"}),
        (1, {"physics": "mjx", "solver_loop": "while"}),
        (0, {"physics": "mjx", "solver_loop": "fixed"}),
        (0, {"physics": "fused"}),
        (1, {"physics": "fused"}),
        (0, {"physics": "fused", "fused_loop": "unrolled"}),
    ],
)
def test_the_physics_matches_the_c_engine_through_the_ground_impact(x64, seed, options):
    dev = max_deviation(envs.make("leg", **options), STEPS, seed)
    assert 500 < dev["first_contact_step"] < 2000  # a fall, then the impact
    assert dev["contact_steps"] > 1000  # and a long stretch in contact
    assert dev["max_abs_qpos"] < QPOS_TOL, dev
    assert dev["max_abs_qvel"] < QVEL_TOL, dev


@pytest.mark.parametrize(
    "options",
    [
        {"physics": "mjx", "solver_iterations": 2, "solver_ls_iterations": 2},
        {
            "physics": "mjx",
            "solver_iterations": 2,
            "solver_ls_iterations": 2,
            "solver_loop": "fixed",
        },
        {"physics": "fused", "fused_iterations": 1},
    ],
)
def test_a_starved_solver_is_caught_by_the_tolerance(x64, options):
    # too few Newton iterations do not converge in contact: the comparison above can fail, and
    # each backend really runs the budget it is given
    dev = max_deviation(envs.make("leg", **options), STEPS, seed=0)
    assert dev["max_abs_qpos"] > 100 * QPOS_TOL
