"""Fixtures shared by every test; shared code (toy envs, the subprocess runner, small settings) is
in `support/`."""

import jax
import pytest


@pytest.fixture
def x64():
    """Runs the test in float64 (numerical tests); restores float32 afterwards."""
    with jax.enable_x64(True):
        yield
