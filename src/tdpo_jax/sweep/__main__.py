"""`python -m tdpo_jax.sweep`: the command line lives in `tdpo_jax.cli.sweep`."""

from tdpo_jax.cli.sweep import main

main()
