"""tdpo_jax environments: Brax envs with pure `reset(key)` / `step(state, action)`.

>>> from tdpo_jax import envs
>>> env = envs.make("pendulum_nlr_v1")
>>> envs.registered()[:3]
"""

from tdpo_jax.envs import leg, pendulum  # noqa: F401  (each family registers its names)
from tdpo_jax.envs.registry import env_class, make, register, registered

__all__ = ["env_class", "make", "register", "registered"]
