"""Package discovery for setuptools; everything else about the build is in pyproject.toml.

The library is src/tdpo_jax/ and the environments are envs/ at the repository's top, installed as
tdpo_jax.envs (pyproject.toml's package-dir maps both). setuptools' `find_packages` finds the
packages under each; pyproject.toml's `[tool.setuptools.packages.find]` cannot, as it names the
packages it finds by their folders and so would install envs/ as a top-level `envs`.
"""

from pathlib import Path

from setuptools import find_packages, setup

here = Path(__file__).parent
setup(
    packages=[
        *find_packages(here / "src", include=["tdpo_jax", "tdpo_jax.*"]),
        *(f"tdpo_jax.{name}" for name in find_packages(here, include=["envs", "envs.*"])),
    ]
)
