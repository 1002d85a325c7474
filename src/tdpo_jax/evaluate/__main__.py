"""`python -m tdpo_jax.evaluate`: the command line lives in `tdpo_jax.cli.evaluate`."""

from tdpo_jax.cli.evaluate import main

main()
