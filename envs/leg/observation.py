"""The leg's observation o = (θ_hip, θ_knee, ω̃_hip, ω̃_knee) with the measured velocity noise
(docs/leg.md#observation-and-sensor-noise).

Reference: SimIF.cpp:1088-1134 (`update_mj_obs`). θ is exact; ω̃ = ω + s·min(1, |ω|)·n_j, where
n is a row of the measured, smooth, non-zero-mean noise table `leg_omega_noise.csv` (401 rows;
row 400 repeats row 399, mimicking the Python generator's wrap-around).
"""

from __future__ import annotations

import functools
import importlib.resources

import jax
import jax.numpy as jnp
import numpy as np

NOISE_FILE = "leg_omega_noise.csv"


@functools.cache
def noise_table() -> np.ndarray:
    """The measured ω-noise table, [401, 2] (hip, knee) in rad/s, float64.

    Read from the installed package (importlib.resources), so `pip install .` is self-contained.
    """
    resource = importlib.resources.files("tdpo_jax.envs.leg").joinpath(NOISE_FILE)
    with resource.open("r") as f:
        table = np.loadtxt(f, delimiter=",", skiprows=1, dtype=np.float64)
    table.setflags(write=False)
    return table


def noise_row(table: jax.Array, noise_index: jax.Array, step: jax.Array) -> jax.Array:
    """The noise row for the observation of s_{step+1}: table[(noise_index + step) mod rows].

    The reset observation o(s_0) uses step = −1, i.e. row noise_index − 1. For noise_index = 0
    that is −1: an out-of-bounds read in the C++ reference; like the Python reference we wrap to
    the last row (a non-negative modulo).

    Args:
      table: [rows, 2] noise table.
      noise_index: [] int, the episode's noise offset drawn at reset.
      step: [] int, the inner step count k of the step that produced s_{k+1}.
    Returns:
      [2] (n_hip, n_knee).
    """
    return table[jnp.mod(noise_index + step, table.shape[0])]


def observe(theta: jax.Array, omega: jax.Array, noise: jax.Array, noise_scale: float) -> jax.Array:
    """o = (θ_hip, θ_knee, ω̃_hip, ω̃_knee) with ω̃ = ω + s·min(1, |ω|)·n.

    Args:
      theta: [2] joint angles (hip, knee).
      omega: [2] true joint velocities.
      noise: [2] noise row n (zeros for the noise-free variants).
      noise_scale: s (reference: omega_noise_scale).
    Returns:
      [4] observation.
    """
    noisy = omega + noise_scale * jnp.minimum(1.0, jnp.abs(omega)) * noise
    return jnp.concatenate([theta, noisy])
