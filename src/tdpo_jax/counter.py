"""A 64-bit step counter that works without `jax_enable_x64` (two uint32 words).

A 40-billion-step run overflows int32 19 times, and float32 cannot count past 2²⁴ exactly, so the
counters in `TrainState` carry high and low 32-bit words and add with carry.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Counter64(NamedTuple):
    high: jax.Array  # []  uint32, the count // 2³²
    low: jax.Array  # []  uint32, the count mod 2³²


def zero_counter() -> Counter64:
    return Counter64(jnp.zeros((), jnp.uint32), jnp.zeros((), jnp.uint32))


def add(counter: Counter64, amount: jax.Array | int) -> Counter64:
    """counter + amount, for 0 ≤ amount < 2³² (a static int or an integer array)."""
    if isinstance(amount, int) and not 0 <= amount < 2**32:
        raise ValueError(f"amount={amount} must be in [0, 2**32) for one addition")
    amount = (
        np.uint32(amount) if isinstance(amount, int) else jnp.asarray(amount).astype(jnp.uint32)
    )
    low = counter.low + amount  # wraps modulo 2³²
    carry = (low < counter.low).astype(jnp.uint32)
    return Counter64(counter.high + carry, low)


def to_int(counter: Counter64) -> np.ndarray | int:
    """The count as Python int (scalar counter) or int64 numpy array (batched counters)."""
    high = np.asarray(jax.device_get(counter.high), np.uint64)
    low = np.asarray(jax.device_get(counter.low), np.uint64)
    value = (high << np.uint64(32)) | low
    return int(value) if value.ndim == 0 else value.astype(np.int64)
