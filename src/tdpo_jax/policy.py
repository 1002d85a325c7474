"""The deterministic tanh MLP policy μ_θ(o) of the reference (docs/algorithm.md#policy).

The network is a flax (linen) module, `MLPPolicy`, whose parameters are a plain dict pytree in
PyTorch's layout, so the reference's state_dicts load as they are and nothing converts at the
module boundary: `{"fc1": {"weight": [64, obs], "bias": [64]}, "fc2": {...}, "fc3_mu": {"weight":
[act, 64], "bias": [act]}}`, and each layer (`TorchDense`) computes y = W x + b. Hidden layers use
tanh; the output is linear (no squashing, no output scale, no action clipping), exactly as
xpo/xpo.py and the C++ MLP. `init_policy` / `apply_policy` are the functional face the rest of the
code uses: `MLPPolicy(...).init` / `.apply` on that dict.
"""

from __future__ import annotations

import io
import re
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from tdpo_jax.files import write_atomic

Params = dict[str, dict[str, jax.Array]]

# reference train.py:36-43: the output layer's weights get Xavier gain 0.001, so μ ≈ 0 at start.
OUTPUT_GAIN = 1e-3


def layer_names(num_hidden: int) -> list[str]:
    """Reference layer names: fc1 … fc{n} for hidden layers, fc{n+1}_mu for the output."""
    return [f"fc{i + 1}" for i in range(num_hidden)] + [f"fc{num_hidden + 1}_mu"]


def xavier_uniform(gain: float = 1.0) -> Callable[[jax.Array, tuple[int, int], Any], jax.Array]:
    """PyTorch's `xavier_uniform_` for an [out, in] weight: U(−b, b), b = gain·√(6/(in + out))."""

    def init(key: jax.Array, shape: tuple[int, int], dtype: Any) -> jax.Array:
        fan_out, fan_in = shape
        bound = gain * np.sqrt(6.0 / (fan_in + fan_out))
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


class TorchDense(nn.Module):
    """y = x Wᵀ + b with PyTorch's parameter names and layout: `weight` [out, in], `bias` [out].

    Xavier-uniform weights (`gain`) and zero biases, as the reference initialises them. The
    weight's key is flax's `params` rng, or `init_key` where the caller splits the keys itself.
    """

    features: int
    gain: float = 1.0
    param_dtype: Any = None  # None: JAX's default float (float64 under x64)

    @nn.compact
    def __call__(self, x: jax.Array, init_key: jax.Array | None = None) -> jax.Array:
        dtype = self.param_dtype or jnp.zeros(()).dtype
        shape = (self.features, x.shape[-1])
        weight_init = xavier_uniform(self.gain)
        weight = self.param(
            "weight", lambda rng: weight_init(rng if init_key is None else init_key, shape, dtype)
        )
        bias = self.param("bias", lambda _: jnp.zeros((self.features,), dtype))
        return x @ weight.T + bias


class MLPPolicy(nn.Module):
    """μ_θ(o) = W_n tanh(… tanh(W₁ o + b₁) …) + b_n: tanh hidden layers fc1 … fc{n−1}, a linear
    output layer fc{n}_mu with Xavier gain `OUTPUT_GAIN`, for obs of shape [..., obs_size]."""

    hidden_sizes: tuple[int, ...]
    action_size: int
    param_dtype: Any = None

    @nn.compact
    def __call__(self, obs: jax.Array, init_key: jax.Array | None = None) -> jax.Array:
        """`init_key` (init only): the reference's initialisation, one key of
        `jax.random.split(init_key, layers)` per layer in order; None: flax's per-layer rngs."""
        names = layer_names(len(self.hidden_sizes))
        keys = [None] * len(names) if init_key is None else jax.random.split(init_key, len(names))
        hidden = obs
        for name, width, key in zip(names[:-1], self.hidden_sizes, keys[:-1], strict=True):
            hidden = jnp.tanh(TorchDense(width, 1.0, self.param_dtype, name=name)(hidden, key))
        output = TorchDense(self.action_size, OUTPUT_GAIN, self.param_dtype, name=names[-1])
        return output(hidden, keys[-1])


def init_policy(
    key: jax.Array,
    obs_size: int,
    action_size: int,
    hidden_sizes: Sequence[int] = (64, 64),
    dtype: jnp.dtype | None = None,
) -> Params:
    """Reference initialisation: Xavier-uniform weights (gain 1, output gain 1e-3), zero biases.

    Args:
      key: PRNG key, split once per layer (`jax.random.split(key, layers)`), as the reference.
      obs_size, action_size: input and output widths.
      hidden_sizes: widths of the tanh layers (reference: [64, 64]).
      dtype: parameter dtype; defaults to JAX's default float (float64 under x64).
    Returns:
      The parameter dict (P = 4610 for 4→64→64→2).
    """
    dtype = dtype or jnp.zeros(()).dtype
    module = MLPPolicy(tuple(hidden_sizes), action_size, dtype)
    return module.init(key, jnp.zeros((obs_size,), dtype), init_key=key)["params"]


def apply_policy(params: Params, obs: jax.Array) -> jax.Array:
    """μ_θ(o) = W₃ tanh(W₂ tanh(W₁ o + b₁) + b₂) + b₃ for obs of shape [..., obs_size]."""
    _, action_size, hidden = policy_shapes(params)
    return MLPPolicy(hidden, action_size).apply({"params": params}, obs)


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


def check_finite(params: Params, what: str = "policy") -> None:
    """Raises ValueError if any parameter is NaN or inf (naming the first such layer)."""
    for layer, d in params.items():
        for kind, v in d.items():
            if not np.all(np.isfinite(np.asarray(v))):
                raise ValueError(
                    f"{what} is not finite: {layer}.{kind} holds NaN or inf; a non-finite policy "
                    "is never saved or evaluated"
                )


def save_policy(path: str | Path, params: Params) -> None:
    """Saves a policy as a flat .npz with the reference's keys (`fc1.weight`, …), atomically
    (a temporary file renamed), and never a non-finite one.

    Raises:
      ValueError: a parameter is NaN or inf (nothing is written).
    """
    check_finite(params, f"policy for {path}")
    flat = {
        f"{layer}.{kind}": np.asarray(v) for layer, d in params.items() for kind, v in d.items()
    }
    buffer = io.BytesIO()
    np.savez(buffer, **flat)
    write_atomic(path, buffer.getvalue())


def load_policy(path: str | Path, dtype: jnp.dtype | None = None) -> Params:
    """Loads a policy .npz (ours, or a reference agent converted from a torch state_dict).

    Raises:
      ValueError: the file is no readable .npz, or its arrays are not the `<layer>.weight` /
        `<layer>.bias` pairs of one MLP (fc1 … fc<n>_mu, each layer's input the previous one's
        output).
    """
    return params_from_arrays(read_npz(path), dtype, source=str(path))


def params_from_arrays(
    flat: dict[str, np.ndarray], dtype: jnp.dtype | None = None, source: str = "policy"
) -> Params:
    """The parameter dict of flat `<layer>.weight` / `<layer>.bias` arrays (a saved .npz's keys).

    Raises:
      ValueError: a key is not of that form, or the layers are not one MLP's chain.
    """
    params: Params = {}
    for key, value in flat.items():
        layer, _, kind = key.partition(".")
        if kind not in ("weight", "bias") or not re.fullmatch(r"fc[1-9][0-9]*(_mu)?", layer):
            raise ValueError(
                f"{source}: unexpected key {key!r}; expected keys like 'fc1.weight', 'fc1.bias', "
                "'fc3_mu.weight' (PyTorch convention y = W x + b)"
            )
        if value.dtype.kind != "f":
            raise ValueError(f"{source}: {key} has dtype {value.dtype}; expected floats")
        params.setdefault(layer, {})[kind] = jnp.asarray(value, dtype=dtype)
    _check_layers(params, source)
    return params


def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """All arrays of an .npz (no pickled objects).

    Raises:
      FileNotFoundError: there is no such file.
      ValueError: it is not a readable .npz archive (truncated, text, a single .npy, pickles).
    """
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError("a single array (.npy), not an .npz archive")
        with data:
            return {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise FileNotFoundError(f"policy file {str(path)!r} does not exist") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as error:
        raise ValueError(
            f"{path} is not a readable policy .npz ({str(error) or type(error).__name__})"
        ) from None


def _check_layers(params: Params, path: str | Path) -> None:
    """fc1 … fc<n>_mu, each with a 2-D weight and a matching bias, chained in → out."""
    names = sorted(params, key=lambda name: int(name[2:].split("_")[0]))
    expected = layer_names(len(names) - 1) if names else ["fc1_mu"]
    if names != expected:
        raise ValueError(f"{path}: layers {names}; expected {expected} (the output is fc<n>_mu)")
    width = None
    for name in names:
        missing = sorted({"weight", "bias"} - set(params[name]))
        if missing:
            raise ValueError(f"{path}: layer {name} has no {' or '.join(missing)}")
        weight, bias = params[name]["weight"], params[name]["bias"]
        if weight.ndim != 2 or bias.shape != (weight.shape[0],):
            raise ValueError(
                f"{path}: {name}.weight {weight.shape} and {name}.bias {bias.shape} do not "
                "match; expected [out, in] and [out]"
            )
        if width is not None and weight.shape[1] != width:
            raise ValueError(
                f"{path}: {name}.weight takes {weight.shape[1]} inputs but the previous layer "
                f"gives {width}"
            )
        width = weight.shape[0]
