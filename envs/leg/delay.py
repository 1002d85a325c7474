"""Fixed-length delay lines (the reference's ring buffers) as pure shift registers
(docs/leg.md#step-order-and-delays).

A delay line of length D + 1 holds the last D + 1 pushed values, oldest first. Pushing a value and
reading the oldest one delays a signal by exactly D pushes. Reference: SimIF.cpp `add_trq_buff`,
`add_obs_buff`, `add_rew_buff`: the first push into a never-pushed buffer fills all of it, which
is what "pre-filled with the first command" means; with D = 0 the line passes values straight
through.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def delay_line(value: jax.Array, delay: int) -> jax.Array:
    """A delay line of `delay` steps filled with `value`.

    Args:
      value: the initial content, any shape S.
      delay: D ≥ 0, the number of pushes a value waits before it is read.
    Returns:
      The buffer, [D + 1, *S].
    """
    return jnp.broadcast_to(value, (delay + 1, *jnp.shape(value)))


def push(buffer: jax.Array, value: jax.Array, fill: jax.Array | bool = False) -> tuple:
    """Pushes `value` and reads the value pushed D pushes ago.

    Args:
      buffer: [D + 1, *S], oldest first.
      value: [*S].
      fill: if true, first fill the whole buffer with `value` (the reference's first push).
    Returns:
      (new buffer, delayed value [*S]).
    """
    buffer = jnp.where(fill, jnp.broadcast_to(value, buffer.shape), buffer)
    buffer = jnp.concatenate([buffer[1:], value[None]], axis=0)
    return buffer, buffer[0]


def push_lanes(buffer: tuple, value: tuple, fill: Any = False) -> tuple:
    """`push` on a delay line held as a tuple of D + 1 slots, each a tuple of entries (scalars
    or [B] lane vectors), for the rollout kernel: (new buffer, delayed value)."""
    if fill is not False:
        buffer = tuple(
            tuple(jnp.where(fill, v, old) for v, old in zip(value, slot, strict=True))
            for slot in buffer
        )
    buffer = (*buffer[1:], tuple(value))
    return buffer, buffer[0]


def lanes_of(buffer: jax.Array) -> tuple:
    """A [D + 1, S] delay line as `push_lanes` holds it."""
    return tuple(tuple(slot) for slot in buffer)
