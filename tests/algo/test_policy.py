"""The policy network, a flax module over the reference's PyTorch-layout dict: the reference's
initialisation and forward pass bit for bit, and the reference agents' .npz unchanged."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax.policy import (
    OUTPUT_GAIN,
    MLPPolicy,
    apply_policy,
    init_policy,
    load_policy,
    policy_shapes,
    save_policy,
)

AGENTS = sorted((Path(__file__).parents[2] / "experiments" / "reference_agents").glob("*.npz"))
SHAPES = [(4, 2, (64, 64)), (5, 3, ()), (6, 2, (16, 32, 8))]


def reference_init(key, obs_size, action_size, hidden_sizes, dtype):
    """The reference's initialisation written out: one split key per layer, Xavier-uniform
    [out, in] weights (gain 1, output 1e-3), zero biases."""
    widths = [obs_size, *hidden_sizes, action_size]
    names = [f"fc{i + 1}" for i in range(len(hidden_sizes))] + [f"fc{len(hidden_sizes) + 1}_mu"]
    params = {}
    for i, (name, k) in enumerate(zip(names, jax.random.split(key, len(names)), strict=True)):
        gain = OUTPUT_GAIN if name.endswith("_mu") else 1.0
        bound = gain * np.sqrt(6.0 / (widths[i] + widths[i + 1]))
        weight = jax.random.uniform(k, (widths[i + 1], widths[i]), dtype, -bound, bound)
        params[name] = {"weight": weight, "bias": jnp.zeros((widths[i + 1],), dtype)}
    return params


def reference_apply(params, obs):
    """y = W x + b per layer, tanh between: the hand-written MLP the flax module replaced."""
    names = sorted(params, key=lambda name: int(name[2:].split("_")[0]))
    hidden = obs
    for name in names[:-1]:
        hidden = jnp.tanh(hidden @ params[name]["weight"].T + params[name]["bias"])
    return hidden @ params[names[-1]]["weight"].T + params[names[-1]]["bias"]


def assert_same_bits(got, expected, same_order=True):
    assert jax.tree.structure(got) == jax.tree.structure(expected)
    if same_order:  # the order save_policy writes (a jit's output comes back with sorted keys)
        for layer in expected:
            assert list(got[layer]) == list(expected[layer])
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(expected), strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("x64", [False, True])
@pytest.mark.parametrize("shape", SHAPES)
def test_init_is_the_reference_initialisation_bit_for_bit(shape, x64):
    with jax.enable_x64(x64):
        dtype = jnp.zeros(()).dtype
        key = jax.random.PRNGKey(7)
        params = init_policy(key, *shape)
        hidden = [f"fc{i + 1}" for i in range(len(shape[2]))]
        assert list(params) == [*hidden, f"fc{len(shape[2]) + 1}_mu"]  # the reference's names
        assert_same_bits(params, reference_init(key, *shape, dtype))
        jitted = jax.jit(init_policy, static_argnums=(1, 2, 3))(key, *shape)
        assert_same_bits(jitted, params, same_order=False)
        assert policy_shapes(params) == shape


@pytest.mark.parametrize("x64", [False, True])
@pytest.mark.parametrize("shape", SHAPES)
def test_apply_gives_the_hand_written_mlps_numbers_bit_for_bit(shape, x64):
    with jax.enable_x64(x64):
        params = jax.tree.map(lambda w: 300.0 * w, init_policy(jax.random.PRNGKey(3), *shape))
        obs = jax.random.normal(jax.random.PRNGKey(1), (33, shape[0]))
        for batch in (obs, obs[0]):
            got = jax.jit(apply_policy)(params, batch)
            np.testing.assert_array_equal(got, jax.jit(reference_apply)(params, batch))
            np.testing.assert_array_equal(
                apply_policy(params, batch), reference_apply(params, batch)
            )
        jac = jax.jit(jax.jacfwd(apply_policy, argnums=1))(params, obs[0])
        np.testing.assert_array_equal(jac, jax.jit(jax.jacfwd(reference_apply, 1))(params, obs[0]))


def test_the_params_dict_is_the_flax_modules_own():
    # No conversion at the module boundary: flax's own init (its per-layer rngs, not the
    # reference's split) declares the same pytree, and .apply takes init_policy's dict as it is.
    module = MLPPolicy((64, 64), 2)
    obs = jnp.ones((5, 4))
    flax_params = module.init(jax.random.PRNGKey(0), obs)["params"]
    params = init_policy(jax.random.PRNGKey(0), 4, 2)
    shapes = jax.tree.map(lambda x: (x.shape, x.dtype), params)
    assert jax.tree.map(lambda x: (x.shape, x.dtype), flax_params) == shapes
    assert shapes["fc1"]["weight"][0] == (64, 4)  # PyTorch's [out, in]
    np.testing.assert_array_equal(module.apply({"params": params}, obs), apply_policy(params, obs))


@pytest.mark.parametrize("path", AGENTS, ids=lambda p: p.stem)
def test_reference_agents_load_and_save_unchanged_bit_for_bit(path, tmp_path, x64):
    raw = dict(np.load(path))
    params = load_policy(path)
    assert {f"{layer}.{kind}" for layer in params for kind in params[layer]} == set(raw)
    for key, value in raw.items():
        layer, kind = key.split(".")
        assert params[layer][kind].dtype == value.dtype == np.float64
        np.testing.assert_array_equal(params[layer][kind], value)
    save_policy(tmp_path / "again.npz", params)
    again = dict(np.load(tmp_path / "again.npz"))
    assert list(again) == list(raw)
    assert all(again[k].tobytes() == raw[k].tobytes() for k in raw)
    # and the forward pass is W x + b with tanh, in float64 numpy
    obs = np.random.default_rng(0).normal(size=(9, 4))
    hidden = np.tanh(np.tanh(obs @ raw["fc1.weight"].T + raw["fc1.bias"]) @ raw["fc2.weight"].T
                     + raw["fc2.bias"])  # fmt: skip
    expected = hidden @ raw["fc3_mu.weight"].T + raw["fc3_mu.bias"]
    np.testing.assert_allclose(apply_policy(params, jnp.asarray(obs)), expected, rtol=1e-12)
