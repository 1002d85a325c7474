import sys
from pathlib import Path

import jax
import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def x64():
    """Runs the test in float64 (numerical tests); restores float32 afterwards."""
    with jax.enable_x64(True):
        yield
