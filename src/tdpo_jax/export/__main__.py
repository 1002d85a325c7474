"""`python -m tdpo_jax.export`: the command line lives in `tdpo_jax.cli.export`."""

from tdpo_jax.cli.export import main

main()
