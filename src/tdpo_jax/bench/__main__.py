"""`python -m tdpo_jax.bench`: the command line lives in `tdpo_jax.cli.bench`."""

from tdpo_jax.cli.bench import main

main()
