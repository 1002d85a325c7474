"""`python -m tdpo_jax.envs` lists the registered environment names."""

from tdpo_jax.envs import registered

print("\n".join(registered()))
