"""`python -m tdpo_jax.hpo`: the command line lives in `tdpo_jax.cli.hpo`."""

from tdpo_jax.cli.hpo import main

main()
