"""Brax's training agents on the JAX this package runs with.

brax 0.14.2 (its newest release) sets up PPO's, SAC's and APG's pmapped training state with
`jax.device_put_replicated`, which JAX deprecated in 0.8.1 and no longer has in 0.10 (brax issue
#671). `ensure_device_put_replicated()` puts back a function with its meaning where it is
missing, built as JAX's pmap migration guide (docs.jax.dev, migrate_pmap) replaces it, so
`brax.training.agents.ppo.train.train` runs on our envs:

    from tdpo_jax.baselines.brax_compat import ensure_device_put_replicated
    ensure_device_put_replicated()
    make_policy, params, metrics = ppo.train(environment=env, ...)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def device_put_replicated(x: Any, devices: Sequence[jax.Device]) -> Any:
    """JAX's removed `device_put_replicated`: every leaf of `x` stacked `len(devices)` times on
    a new leading axis, one copy per device (the layout `jax.pmap` reads its inputs in)."""
    sharding = NamedSharding(Mesh(np.array(devices), ("devices",)), PartitionSpec("devices"))
    return jax.tree.map(
        lambda leaf: jax.device_put(jnp.stack([jnp.asarray(leaf)] * len(devices)), sharding), x
    )


def ensure_device_put_replicated() -> None:
    """Installs `device_put_replicated` as `jax.device_put_replicated` if this JAX lacks it
    (idempotent; a JAX that still has its own keeps it)."""
    if not hasattr(jax, "device_put_replicated"):
        jax.device_put_replicated = device_put_replicated
