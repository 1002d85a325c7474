"""`python -m tdpo_jax` is `python -m tdpo_jax.train`."""

from tdpo_jax.cli.train import main

main()
