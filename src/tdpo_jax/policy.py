"""The deterministic tanh MLP policy μ_θ(o) of the reference (REFERENCE_TDPO.md §2).

Parameters are a plain dict pytree in PyTorch's layout, so the reference's state_dicts load as they
are: `{"fc1": {"weight": [64, obs], "bias": [64]}, "fc2": {...}, "fc3_mu": {"weight": [act, 64],
"bias": [act]}}` and each layer computes y = W x + b. Hidden layers use tanh; the output is linear
(no squashing, no output scale, no action clipping), exactly as xpo/xpo.py and the C++ MLP.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

Params = dict[str, dict[str, jax.Array]]

# reference train.py:36-43: the output layer's weights get Xavier gain 0.001, so μ ≈ 0 at start.
OUTPUT_GAIN = 1e-3


def layer_names(num_hidden: int) -> list[str]:
    """Reference layer names: fc1 … fc{n} for hidden layers, fc{n+1}_mu for the output."""
    return [f"fc{i + 1}" for i in range(num_hidden)] + [f"fc{num_hidden + 1}_mu"]


def init_policy(
    key: jax.Array,
    obs_size: int,
    action_size: int,
    hidden_sizes: Sequence[int] = (64, 64),
    dtype: jnp.dtype | None = None,
) -> Params:
    """Reference initialisation: Xavier-uniform weights (gain 1, output gain 1e-3), zero biases.

    Args:
      key: PRNG key.
      obs_size, action_size: input and output widths.
      hidden_sizes: widths of the tanh layers (reference: [64, 64]).
      dtype: parameter dtype; defaults to JAX's default float (float64 under x64).
    Returns:
      The parameter dict (P = 4610 for 4→64→64→2).
    """
    dtype = dtype or jnp.zeros(()).dtype
    widths = [obs_size, *hidden_sizes, action_size]
    names = layer_names(len(hidden_sizes))
    keys = jax.random.split(key, len(names))
    params: Params = {}
    for i, (name, layer_key) in enumerate(zip(names, keys, strict=True)):
        fan_in, fan_out = widths[i], widths[i + 1]
        gain = OUTPUT_GAIN if name.endswith("_mu") else 1.0
        bound = gain * np.sqrt(6.0 / (fan_in + fan_out))
        weight = jax.random.uniform(layer_key, (fan_out, fan_in), dtype, -bound, bound)
        params[name] = {"weight": weight, "bias": jnp.zeros((fan_out,), dtype)}
    return params


def apply_policy(params: Params, obs: jax.Array) -> jax.Array:
    """μ_θ(o) = W₃ tanh(W₂ tanh(W₁ o + b₁) + b₂) + b₃ for obs of shape [..., obs_size]."""
    names = sorted(params, key=lambda name: int(name[2:].split("_")[0]))
    hidden = obs
    for name in names[:-1]:
        hidden = jnp.tanh(hidden @ params[name]["weight"].T + params[name]["bias"])
    out = params[names[-1]]
    return hidden @ out["weight"].T + out["bias"]


def policy_shapes(params: Params) -> tuple[int, int, tuple[int, ...]]:
    """(obs_size, action_size, hidden_sizes) of a parameter dict."""
    names = sorted(params, key=lambda name: int(name[2:].split("_")[0]))
    obs_size = params[names[0]]["weight"].shape[1]
    hidden = tuple(params[name]["weight"].shape[0] for name in names[:-1])
    return obs_size, params[names[-1]]["weight"].shape[0], hidden


def check_policy_fits(params: Params, observation_size: int, action_size: int, env: str) -> None:
    """Raises a ValueError naming both shapes unless the policy maps `env`'s observations to
    its actions."""
    obs_size, act_size, _ = policy_shapes(params)
    if (obs_size, act_size) != (observation_size, action_size):
        raise ValueError(
            f"policy maps {obs_size} → {act_size} but {env} has observation size "
            f"{observation_size} and action size {action_size}"
        )


def save_policy(path: str | Path, params: Params) -> None:
    """Saves a policy as a flat .npz with the reference's keys (`fc1.weight`, …)."""
    flat = {
        f"{layer}.{kind}": np.asarray(v) for layer, d in params.items() for kind, v in d.items()
    }
    np.savez(path, **flat)


def load_policy(path: str | Path, dtype: jnp.dtype | None = None) -> Params:
    """Loads a policy .npz (ours, or a reference agent converted from a torch state_dict).

    Raises:
      ValueError: the file's keys are not `<layer>.weight` / `<layer>.bias` pairs of an MLP.
    """
    with np.load(path) as data:
        flat = {key: data[key] for key in data.files}
    return params_from_arrays(flat, dtype, source=str(path))


def params_from_arrays(
    flat: dict[str, np.ndarray], dtype: jnp.dtype | None = None, source: str = "policy"
) -> Params:
    """The parameter dict of flat `<layer>.weight` / `<layer>.bias` arrays (a saved .npz's keys).

    Raises:
      ValueError: a key is not of that form, or there is no output layer `fc<k>_mu`.
    """
    params: Params = {}
    for key, value in flat.items():
        layer, _, kind = key.partition(".")
        if kind not in ("weight", "bias") or not layer.startswith("fc"):
            raise ValueError(
                f"{source}: unexpected key {key!r}; expected keys like 'fc1.weight', 'fc1.bias', "
                "'fc3_mu.weight' (PyTorch convention y = W x + b)"
            )
        params.setdefault(layer, {})[kind] = jnp.asarray(value, dtype=dtype)
    if not any(name.endswith("_mu") for name in params):
        raise ValueError(f"{source}: no output layer 'fc<k>_mu' among {sorted(params)}")
    return params
