"""Non-finite values never reach the policy: an iteration whose numbers are not all finite is
rejected (parameters and σ unchanged), and says which quantity was at fault.

A NaN or inf from an env (a reward, an observation), from an extreme setting (a huge step) or
from CG turns the whole policy into NaN for good if it is applied once, and the c = 0 line-search
candidate does not protect it (0·NaN = NaN). `nonfinite_mask` tests each quantity where it
arises; `keep_if_finite` selects the old state when any test fails. With every value finite the
selection returns the new values unchanged, so a healthy run is bit-identical with or without it.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

# Bits of IterationMetrics.nonfinite_mask: which quantity held a NaN or inf.
NONFINITE_SAMPLE = 1  # the DeVine batch: advantages, window observations/actions, base returns
NONFINITE_DIRECTION = 2  # the surrogate gradient g, the CG solution x, xᵀAx, α_max
NONFINITE_SEARCH = 4  # a line-search payoff
NONFINITE_UPDATE = 8  # the new parameters, σ or the explorer's Adam moments
_NAMES = {
    NONFINITE_SAMPLE: "the sample batch (advantages, observations or returns)",
    NONFINITE_DIRECTION: "the CG solution or step",
    NONFINITE_SEARCH: "a line-search payoff",
    NONFINITE_UPDATE: "the updated parameters or σ",
}


def all_finite(tree: Any) -> jax.Array:
    """[] bool: every inexact leaf of `tree` is finite (integer leaves always are)."""
    leaves = [x for x in jax.tree.leaves(tree) if jnp.issubdtype(jnp.result_type(x), jnp.inexact)]
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves])) if leaves else True


def nonfinite_mask(sample: Any, direction: Any, search: Any, update: Any) -> jax.Array:
    """[] int32: the NONFINITE_* bits of the groups that hold a non-finite value (0: none)."""
    groups = (
        (NONFINITE_SAMPLE, sample),
        (NONFINITE_DIRECTION, direction),
        (NONFINITE_SEARCH, search),
        (NONFINITE_UPDATE, update),
    )
    bits = [jnp.where(all_finite(tree), 0, bit) for bit, tree in groups]
    return jnp.sum(jnp.stack(bits)).astype(jnp.int32)


def keep_if_finite(mask: jax.Array, old: Any, new: Any) -> Any:
    """`new` where `mask` is 0, else `old` (leaf by leaf)."""
    accept = mask == 0
    return jax.tree.map(lambda o, n: jnp.where(accept, n, o), old, new)


def describe(mask: int) -> str:
    """The quantities named by a mask's bits, in words ('none' for 0)."""
    names = [name for bit, name in _NAMES.items() if mask & bit]
    return ", ".join(names) if names else "none"
