"""The Wasserstein (H₂) and sensitivity (H₁) products against materialised JᵀJ matrices."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from tdpo_jax import curvature
from tdpo_jax.config import HParams
from tdpo_jax.policy import apply_policy, init_policy

N, L, OBS, ACT = 6, 3, 3, 2


@pytest.fixture
def problem(x64):
    key_p, key_o, key_v = jax.random.split(jax.random.PRNGKey(3), 3)
    params = init_policy(key_p, OBS, ACT, (5, 4))
    # A non-trivial output layer, so that every parameter block has a sizeable Jacobian.
    params["fc3_mu"]["weight"] = params["fc3_mu"]["weight"] * 1000.0
    obs = jax.random.normal(key_o, (N, L, OBS))
    flat, unravel = ravel_pytree(params)
    vectors = jax.random.normal(key_v, (4, flat.size))
    return params, obs, flat, unravel, vectors


def dense_gauss_newton(fn, flat, unravel):
    jac = jax.jacfwd(lambda f: fn(unravel(f)).reshape(-1))(flat)  # [outputs, P]
    return jac.T @ jac / N


def relative_error(a, b):
    return float(jnp.linalg.norm(a - b) / jnp.linalg.norm(b))


@pytest.mark.parametrize("kind", ["wasserstein", "sensitivity"])
def test_product_equals_materialised_matrix(problem, kind):
    params, obs, flat, unravel, vectors = problem
    if kind == "wasserstein":
        product = curvature.wasserstein_product(params, obs)
        dense = dense_gauss_newton(lambda p: apply_policy(p, obs), flat, unravel)
    else:
        product = curvature.sensitivity_product(params, obs)
        dense = dense_gauss_newton(lambda p: curvature.policy_obs_jacobian(p, obs), flat, unravel)
    for v in vectors:
        assert relative_error(product(v), dense @ v) < 1e-10


@pytest.mark.parametrize("kind", ["wasserstein", "sensitivity"])
def test_product_is_symmetric_positive_semidefinite(problem, kind):
    params, obs, flat, _, vectors = problem
    make = curvature.wasserstein_product if kind == "wasserstein" else curvature.sensitivity_product
    matrix = curvature.materialize(make(params, obs), flat.size, flat.dtype)
    np.testing.assert_allclose(matrix, matrix.T, rtol=0, atol=1e-10 * jnp.abs(matrix).max())
    eigenvalues = jnp.linalg.eigvalsh(matrix)
    assert eigenvalues.min() > -1e-10 * eigenvalues.max()
    for v in vectors:  # vᵀHv ≥ 0 through the matrix-free product too
        assert jnp.vdot(v, make(params, obs)(v)) >= 0


def test_sensitivity_jacobian_matches_finite_differences(problem):
    params, obs, *_ = problem
    jac = curvature.policy_obs_jacobian(params, obs)  # [N, L, act, obs]
    eps = 1e-6
    for k in range(OBS):
        step = jnp.zeros(OBS).at[k].set(eps)
        fd = (apply_policy(params, obs + step) - apply_policy(params, obs - step)) / (2 * eps)
        np.testing.assert_allclose(jac[..., k], fd, rtol=1e-7, atol=1e-9)


def test_operator_combines_damping_and_sensitivity(problem):
    params, obs, flat, unravel, vectors = problem
    hparams = HParams(wasserstein_coef=4.0, sensitivity_coef=3.0, cg_damping=0.5)
    h2 = dense_gauss_newton(lambda p: apply_policy(p, obs), flat, unravel)
    h1 = dense_gauss_newton(lambda p: curvature.policy_obs_jacobian(p, obs), flat, unravel)
    dense = h2 + 0.5 * jnp.eye(flat.size) + (3.0 / 4.0) * h1
    with_h1 = curvature.tdpo_operator(params, obs, hparams, use_sensitivity=True)
    without = curvature.tdpo_operator(params, obs, hparams, use_sensitivity=False)
    for v in vectors:
        assert relative_error(with_h1(v), dense @ v) < 1e-10
        assert relative_error(without(v), (h2 + 0.5 * jnp.eye(flat.size)) @ v) < 1e-10
