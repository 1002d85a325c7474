"""Conjugate gradient against dense solves, its stop rule, and under jit/vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax.cg import conjugate_gradient


def spd_matrix(key, size, condition):
    q, _ = jnp.linalg.qr(jax.random.normal(key, (size, size)))
    eigenvalues = jnp.logspace(0, np.log10(condition), size)
    return (q * eigenvalues) @ q.T


@pytest.mark.parametrize("size,condition", [(10, 10.0), (40, 1e3)])
def test_matches_dense_solve(x64, size, condition):
    key_a, key_b = jax.random.split(jax.random.PRNGKey(size))
    a = spd_matrix(key_a, size, condition)
    b = jax.random.normal(key_b, (size,))
    x, info = conjugate_gradient(lambda v: a @ v, b, max_iterations=4 * size, tol=1e-11)
    expected = jnp.linalg.solve(a, b)
    assert float(jnp.linalg.norm(x - expected) / jnp.linalg.norm(expected)) < 1e-8
    assert bool(info.converged)
    assert int(info.iterations) <= 4 * size
    np.testing.assert_allclose(info.xAx, x @ a @ x, rtol=1e-8)
    np.testing.assert_allclose(info.residual_sq_init, b @ b, rtol=1e-12)
    np.testing.assert_allclose(info.residual_sq_final, jnp.sum((b - a @ x) ** 2), atol=1e-18)


def test_reports_non_convergence_on_ill_conditioned_system(x64):
    key_a, key_b = jax.random.split(jax.random.PRNGKey(0))
    a = spd_matrix(key_a, 60, 1e12)
    b = jax.random.normal(key_b, (60,))
    x, info = conjugate_gradient(lambda v: a @ v, b, max_iterations=11, tol=1e-5)
    assert not bool(info.converged)
    assert int(info.iterations) == 11  # the whole budget was used
    assert float(jnp.sqrt(jnp.sum((b - a @ x) ** 2))) > 1e-5
    assert jnp.all(jnp.isfinite(x))


def test_stops_at_tolerance_and_on_zero_rhs(x64):
    a = jnp.diag(jnp.array([1.0, 2.0, 3.0]))
    # Three distinct eigenvalues: exact in three steps, so the budget of 11 is not used up.
    x, info = conjugate_gradient(lambda v: a @ v, jnp.ones(3), max_iterations=11, tol=1e-5)
    assert int(info.iterations) == 3 and bool(info.converged)
    np.testing.assert_allclose(x, 1.0 / jnp.array([1.0, 2.0, 3.0]), rtol=1e-10)
    x0, info0 = conjugate_gradient(lambda v: a @ v, jnp.zeros(3), max_iterations=11, tol=1e-5)
    assert int(info0.iterations) == 0 and jnp.all(x0 == 0) and bool(info0.converged)


def test_jit_and_vmap_match_single_solves(x64):
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    conditions = [2.0, 1e2, 1e8]
    mats = jnp.stack([spd_matrix(k, 12, c) for k, c in zip(keys, conditions, strict=True)])
    rhs = jax.random.normal(jax.random.PRNGKey(2), (3, 12))

    def solve(a, b):
        return conjugate_gradient(lambda v: a @ v, b, max_iterations=10, tol=1e-6)

    xs, infos = jax.jit(jax.vmap(solve))(mats, rhs)
    for i in range(3):
        x, info = solve(mats[i], rhs[i])
        np.testing.assert_allclose(xs[i], x, rtol=1e-10, atol=1e-12)
        assert int(infos.iterations[i]) == int(info.iterations)
        assert bool(infos.converged[i]) == bool(info.converged)
    # The lanes really differ: the well-conditioned one converges early, the worst does not.
    assert bool(infos.converged[0]) and not bool(infos.converged[2])
