"""Fixtures shared by every test; shared code (toy envs, the subprocess runner, small settings) is
in `support/`."""

import os
import tempfile
from pathlib import Path

import jax
import pytest

# One persistent compilation cache for the tests of a run (both xdist workers): a program that
# several tests build alike (the same env rollout, the same iteration) compiles once. Per user,
# under the temp folder; TDPO_JAX_TEST_CACHE names another (e.g. a fresh one to time the suite).
_CACHE = os.environ.get("TDPO_JAX_TEST_CACHE") or str(
    Path(tempfile.gettempdir()) / f"tdpo_jax_test_cache_{os.getuid()}"
)
jax.config.update("jax_compilation_cache_dir", _CACHE)
# and for the commands the tests run as child processes (train's --compile-cache auto takes it),
# so that none of them writes a cache into the user's home
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


@pytest.fixture
def x64():
    """Runs the test in float64 (numerical tests); restores float32 afterwards."""
    with jax.enable_x64(True):
        yield
