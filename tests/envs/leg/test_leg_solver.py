"""The solver options inside the leg env: MJX's `solver_loop` and the fused physics' loop form.

LegConfig.solver_loop = "fixed" (envs/leg/mjx_solver.py, MJX only):

The fixed loop runs every Newton iteration of the budget whatever `solver_tolerance` says, so with
a loose tolerance it must still land where the early-exit loop lands at the tight default, while
the early-exit loop at that loose tolerance stops short (so the comparison can fail: a wiring that
ignored `solver_loop` would follow the loose early-exit loop). Float64, 200 steps of 4 kHz from a
state that starts in ground contact. The C-engine agreement of the fixed loop is in
test_leg_c_engine.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax import envs


def _qpos_trajectory(**overrides) -> np.ndarray:
    overrides = {"physics": "mjx", **overrides}
    env = envs.make("leg", pos_slider_init=(0.25, 0.25), **overrides)  # foot on the ground

    def step(state, _):
        state = env.step(state, jnp.zeros(env.action_size))
        return state, state.pipeline_state.data.qpos

    run = jax.jit(lambda s: jax.lax.scan(step, s, None, length=200)[1])
    return np.asarray(run(env.reset(jax.random.PRNGKey(0))))


def test_the_fixed_loop_runs_the_whole_budget_in_the_env(x64):
    tight = _qpos_trajectory(solver_loop="while")
    fixed_loose = _qpos_trajectory(solver_loop="fixed", solver_tolerance=0.5)
    while_loose = _qpos_trajectory(solver_loop="while", solver_tolerance=0.5)
    assert np.max(np.abs(fixed_loose - tight)) < 1e-9
    assert np.max(np.abs(while_loose - tight)) > 1e-7  # the early exit does change the result


def test_the_fused_loop_forms_agree_with_each_other_and_mjx(x64):
    # the fused solver's Newton iterations in a fori_loop or written out are the same arithmetic
    # and the early exit stops only at the minimiser (standing on the ground, warm-started: here
    # even 1 iteration is exact, so the iteration count is checked along the C-engine drops,
    # test_leg_c_engine.py, and from cold starts in test_leg_fused.py)
    assert envs.make("leg", fused_loop="unrolled").physics.loop == "unrolled"  # it is wired
    scan = _qpos_trajectory(physics="fused", fused_loop="scan")
    unrolled = _qpos_trajectory(physics="fused", fused_loop="unrolled")
    early_exit = _qpos_trajectory(physics="fused", fused_loop="while")
    mjx = _qpos_trajectory(solver_loop="while")
    assert np.max(np.abs(scan - unrolled)) < 1e-12
    assert np.max(np.abs(scan - early_exit)) < 1e-12
    assert np.max(np.abs(scan - mjx)) < 1e-9


def test_a_bad_solver_loop_is_named():
    with pytest.raises(ValueError, match="solver_loop must be 'while' or 'fixed', got 'fast'"):
        envs.make("leg", solver_loop="fast")
    with pytest.raises(ValueError, match="fused_loop must be one of .* got 'fast'"):
        envs.make("leg", fused_loop="fast")
    with pytest.raises(ValueError, match="physics must be 'fused' or 'mjx', got 'warp'"):
        envs.make("leg", physics="warp")
