"""The adaptive exploration update: REINFORCE gradient and one Adam step on log σ."""

import jax
import jax.numpy as jnp
import numpy as np

from tdpo_jax.explorer import init_explorer, reinforce_loss, update_explorer


def test_reinforce_gradient_matches_closed_form(x64):
    key_a, key_e = jax.random.split(jax.random.PRNGKey(0))
    log_std = jnp.log(jnp.array([0.5, 2.0]))
    offsets = jax.random.normal(key_e, (64, 2)) * jnp.exp(log_std)
    advantages = jax.random.normal(key_a, (64,))
    grad = jax.grad(reinforce_loss)(log_std, offsets, advantages)
    # reference xpo.py:999-1036: −(1/N) Σ_i Â_i (ε_ij²/σ_j² − 1)
    closed = -jnp.mean(advantages[:, None] * (offsets**2 / jnp.exp(log_std) ** 2 - 1), axis=0)
    np.testing.assert_allclose(grad, closed, rtol=1e-12)


def test_adam_step_shrinks_sigma_when_large_offsets_hurt(x64):
    state = init_explorer(2, 4.5, jnp.float64)
    np.testing.assert_allclose(jnp.exp(state.log_std), [4.5, 4.5])
    offsets = jnp.array([[9.0, 9.0], [0.5, 0.5], [-9.0, -9.0], [-0.5, 0.5]])
    advantages = jnp.array([-1.0, 1.0, -1.0, 1.0])  # big perturbations lose, small ones win
    new = update_explorer(state, offsets, advantages, 1e-2)
    # The first Adam step has magnitude ≈ lr in every coordinate.
    np.testing.assert_allclose(new.log_std - state.log_std, [-1e-2, -1e-2], rtol=1e-5)
