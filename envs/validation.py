"""Validation of every env's config: field types from the config dataclass's annotations
(`tdpo_jax.fields`), then the ranges the config class carries, checked by `envs.make`.

A config class names its ranges in `RANGES` (field → (check, what is valid); the checks below are
the common ones) and may add a check across fields in a `check_consistency()` method. A wrong type
(`episode_length=2.5`, `dt='abc'`), a non-finite float (`dt=inf`) or an out-of-range value
(`dt=-0.05`, which would integrate backwards in time) is one clear error naming the env, the
field, the value and what is valid. String choices (`reward`, `ground_contact`, …) are the
config's own `__post_init__` checks; a config class without `RANGES` gets the type checks.
"""

from __future__ import annotations

from typing import Any

from tdpo_jax.fields import check_dataclass, check_ranges

POSITIVE = (lambda v: v > 0, "a finite number > 0")
NON_NEGATIVE = (lambda v: v >= 0, "a finite number ≥ 0")
AT_LEAST_ONE = (lambda v: v >= 1, "an integer ≥ 1")
DISCOUNT = (lambda v: 0 < v < 1, "0 < discount < 1")
INTERVAL = (lambda v: v[0] <= v[1], "(lo, hi) with lo ≤ hi")
BOUNDS = (lambda v: v[0] < v[1], "(lo, hi) with lo < hi")


def validate_env_config(config: Any, env_name: str = "env") -> Any:
    """`config` with its field types checked (and ints given for floats made floats), then its
    ranges; raises ValueError `env <name>: invalid <field>=<value>; valid: <what>`."""
    try:
        config = check_dataclass(config)
        check_ranges(config, getattr(type(config), "RANGES", {}))
        check_consistency = getattr(config, "check_consistency", None)
        if check_consistency is not None:
            check_consistency()
    except ValueError as error:
        raise ValueError(f"env {env_name}: {error}") from None
    return config
