"""A baseline's deterministic policy in our MLP layout plus the transform around it.

Every baseline library wraps its network differently: Brax PPO and rejax TD3 squash the mean
with tanh, rejax PPO and sb3 TRPO clip it to the action box, and all of them act in [−1, 1]
while our envs take N·m. So a saved baseline policy is our tanh MLP (`tdpo_jax.policy` layout,
linear output μ) plus a `PolicyTransform`:

    o_norm = (o − obs_mean) / obs_std
    a      = action_scale · squash(μ(o_norm)),  squash ∈ {none, tanh, clip to [−1, 1]}

`PolicyTransformEnv` applies the transform inside the env, so the unchanged greedy rollout
(`tdpo_jax.rollout.rollout`) and `tdpo_jax.evaluate` score the baseline exactly as it acts.
Files are .npz with the MLP keys (`fc1.weight`, …) and `transform.*` keys.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State, Wrapper

from tdpo_jax.files import write_atomic
from tdpo_jax.policy import Params, params_from_arrays, read_npz

SQUASHES = ("none", "tanh", "clip")
_PREFIX = "transform."


class PolicyTransform(NamedTuple):
    """Observation normalisation before, and action squash and scale after, the MLP."""

    squash: str  # one of SQUASHES (static: a Python string)
    action_scale: jax.Array  # [act]  env units per unit of the library's action
    obs_mean: jax.Array  # [obs]
    obs_std: jax.Array  # [obs]


def identity_transform(obs_size: int, action_size: int, action_scale: float) -> PolicyTransform:
    """No squash, no normalisation: the action is `action_scale` times the policy output."""
    return PolicyTransform(
        squash="none",
        action_scale=jnp.full((action_size,), action_scale),
        obs_mean=jnp.zeros((obs_size,)),
        obs_std=jnp.ones((obs_size,)),
    )


def squash_action(transform: PolicyTransform, output: jax.Array) -> jax.Array:
    """a = action_scale · squash(output)."""
    if transform.squash == "tanh":
        output = jnp.tanh(output)
    elif transform.squash == "clip":
        output = jnp.clip(output, -1.0, 1.0)
    elif transform.squash != "none":
        raise ValueError(f"unknown squash {transform.squash!r}; valid: {', '.join(SQUASHES)}")
    return transform.action_scale * output


class PolicyTransformEnv(Wrapper):
    """The env as the library's policy sees it: normalised observations, actions in its units.

    `episode_length` (the horizon) is exposed for adapters that ask for it (rejax's Brax bridge).
    """

    def __init__(self, env: Env, transform: PolicyTransform, episode_length: int | None = None):
        super().__init__(env)
        self.transform = transform
        self.episode_length = episode_length

    def _observe(self, state: State) -> State:
        t = self.transform
        obs = (state.obs - t.obs_mean.astype(state.obs.dtype)) / t.obs_std.astype(state.obs.dtype)
        return state.replace(obs=obs)

    def reset(self, rng: jax.Array) -> State:
        return self._observe(self.env.reset(rng))

    def step(self, state: State, action: jax.Array) -> State:
        action = squash_action(self.transform, action).astype(state.obs.dtype)
        return self._observe(self.env.step(state, action))


def save_transformed_policy(path: str | Path, params: Params, transform: PolicyTransform) -> None:
    """Writes the MLP (`fc1.weight`, …) and the transform (`transform.*`) into one .npz."""
    if transform.squash not in SQUASHES:
        raise ValueError(f"unknown squash {transform.squash!r}; valid: {', '.join(SQUASHES)}")
    flat = {
        f"{layer}.{kind}": np.asarray(v) for layer, d in params.items() for kind, v in d.items()
    }
    flat[_PREFIX + "squash"] = np.array(transform.squash)
    for name in ("action_scale", "obs_mean", "obs_std"):
        flat[_PREFIX + name] = np.asarray(getattr(transform, name))
    buffer = io.BytesIO()
    np.savez(buffer, **flat)
    write_atomic(path, buffer.getvalue())  # whole or not at all


def has_transform(path: str | Path) -> bool:
    """Whether a policy .npz carries a `PolicyTransform` (a baseline's policy)."""
    return any(key.startswith(_PREFIX) for key in read_npz(path))


def load_transformed_policy(
    path: str | Path, dtype: jnp.dtype | None = None
) -> tuple[Params, PolicyTransform]:
    """Reads a file of `save_transformed_policy`.

    Raises:
      ValueError: a transform key is missing or the squash is unknown.
    """
    flat = read_npz(path)
    fields = {
        key.removeprefix(_PREFIX): flat.pop(key) for key in list(flat) if key.startswith(_PREFIX)
    }
    missing = sorted(set(PolicyTransform._fields) - set(fields))
    if missing:
        raise ValueError(f"{path}: missing transform key(s) {[_PREFIX + m for m in missing]}")
    squash = str(fields["squash"])
    if squash not in SQUASHES:
        raise ValueError(f"{path}: unknown squash {squash!r}; valid: {', '.join(SQUASHES)}")
    check_transform_arrays(fields, path)
    transform = PolicyTransform(
        squash=squash,
        **{name: jnp.asarray(fields[name], dtype) for name in PolicyTransform._fields[1:]},
    )
    return params_from_arrays(flat, dtype, source=str(path)), transform


# Transform array → (check of every element, what is valid): a zero std divides by zero and a
# NaN scale makes every action NaN, which would score as NaN rather than fail.
_TRANSFORM_RANGES = {
    "action_scale": (lambda a: np.isfinite(a) & (a > 0), "finite and > 0"),
    "obs_mean": (np.isfinite, "finite"),
    "obs_std": (lambda a: np.isfinite(a) & (a > 0), "finite and > 0"),
}


def check_transform_arrays(fields: dict[str, np.ndarray], path: str | Path) -> None:
    """Raises ValueError naming the first transform array with a bad element."""
    for name, (ok, valid) in _TRANSFORM_RANGES.items():
        values = np.asarray(fields[name])
        if values.dtype.kind not in "fiu":
            raise ValueError(
                f"{path}: {_PREFIX}{name} holds {values.dtype} values; expected floats"
            )
        bad = ~np.asarray(ok(values.astype(np.float64)), bool)
        if bad.any():
            index = int(np.flatnonzero(bad.ravel())[0])
            value = float(values.astype(np.float64).ravel()[index])
            raise ValueError(
                f"{path}: {_PREFIX}{name}[{index}] = {value!r}; every element must be {valid}"
            )
