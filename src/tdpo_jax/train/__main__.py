"""`python -m tdpo_jax.train`: the command line lives in `tdpo_jax.cli.train`."""

from tdpo_jax.cli.train import main

main()
