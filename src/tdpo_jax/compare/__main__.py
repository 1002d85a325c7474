"""`python -m tdpo_jax.compare`: the command line lives in `tdpo_jax.cli.compare`."""

from tdpo_jax.cli.compare import main

main()
