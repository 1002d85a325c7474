"""`python -m tdpo_jax.render`: the command line lives in `tdpo_jax.cli.render`."""

from tdpo_jax.cli.render import main

main()
