"""Batched rollouts as one Pallas kernel: all T steps of env + policy without leaving the device.

Why a kernel: an iteration is two chains of T dependent steps (DeVine, then the line search), and
as a `lax.scan` every step costs several kernel launches and a loop predicate, tens of µs on a GPU
for a few kFLOP per lane (docs/performance.md). Here one program per block of `block` lanes runs
the whole time loop in a `fori_loop`: the env state of its lanes stays in registers as [block]
vectors, the policy weights are loaded once, the env's tables (the leg's noise) are read with
per-lane gathers, and only what the surrogate reads is written back: the discounted, undiscounted
and branch returns, the steps before `done` and the window's observations and actions.

The transition is the env's own, in lane form (`tdpo_jax.envs.base.LaneModel`); the reset runs
outside (vmapped, once). The semantics are `rollout.rollout`'s, lane for lane: that scan is the
kernel's oracle (tests/algo/test_rollout_kernel.py). On a CPU `interpret=True` runs the same kernel
through XLA (what the tests use); on a GPU the Triton backend compiles it.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
from brax.envs.base import Env

from tdpo_jax.policy import Params
from tdpo_jax.rollout import RolloutResult

# Lanes per program when none is given: one lane a program on a GPU, where it ran the leg's step
# in 16 µs against the scan's 57 µs in the same run (blocks of 32 had been slower than the scan,
# BENCHMARKS.md); interpreted on a CPU the programs run one after another, so there blocks of 32
# (≥ 16 for Triton's dot).
GPU_BLOCK, INTERPRETED_BLOCK = 1, 32
MIN_DOT = 16  # Triton's smallest dot dimension
BLOCK_RULE = f"1 or a power of 2 ≥ {MIN_DOT}"  # the lanes per program `valid_block` accepts
# The hidden layers' products: "ieee" in float32 FMAs; "tf32x3" on tensor cores as three TF32
# products (high·high + high·low + low·high), ~float32 accuracy at a fraction of the instructions.
DOT_PRECISIONS = ("ieee", "tf32x3")


def _lane_model_or_none(env: Env) -> Any:
    """`env.lane_model()` where the env has that method, else None."""
    return env.lane_model() if callable(getattr(env, "lane_model", None)) else None


def _interpreted(interpret: bool | None) -> bool:
    """`interpret` as given, or (None) whether JAX's default backend is a CPU."""
    return jax.default_backend() == "cpu" if interpret is None else interpret


def lane_model(env: Env) -> Any:
    """`env`'s `LaneModel`; raises a ValueError saying so when it has none."""
    model = _lane_model_or_none(env)
    if model is None:
        raise ValueError(
            f"rollout='kernel' needs an env with a lane model (the leg with fused physics and the "
            f"pendulums have one); {type(env).__name__} has none: use rollout='scan'"
        )
    return model


def supports(env: Env) -> bool:
    """Whether `env` has a lane model (the kernel can run it)."""
    return _lane_model_or_none(env) is not None


def uses_kernel(config: Any, env: Env, backend: str | None = None) -> bool:
    """Whether a `TDPOConfig`'s rollouts run in the kernel for `env` on `backend` (JAX's default
    backend when None): `rollout="kernel"` always; `"auto"` on a GPU for an env whose lane model
    says the kernel is faster there (`LaneModel.gpu_default`), unless a setting only the scan has
    is asked for (`scan_unroll` > 1, `lane_devices` > 1); `"scan"` never."""
    if config.rollout != "auto":
        return config.rollout == "kernel"
    if (backend or jax.default_backend()) != "gpu" or config.scan_unroll > 1:
        return False
    model = _lane_model_or_none(env)
    return model is not None and model.gpu_default and config.lane_devices == 1


def default_block(interpret: bool | None = None) -> int:
    """Lanes per program when none is given (`GPU_BLOCK` compiled, `INTERPRETED_BLOCK`
    interpreted); `interpret` as `rollouts` (default: on a CPU backend)."""
    return INTERPRETED_BLOCK if _interpreted(interpret) else GPU_BLOCK


def valid_block(block: int) -> bool:
    """Whether the kernel runs `block` lanes per program (`BLOCK_RULE`): one lane, or a block
    as wide as Triton's smallest dot at least, a power of 2 like every Triton shape."""
    return block == 1 or (block >= MIN_DOT and block & (block - 1) == 0)


def _pow2(n: int, least: int = 1) -> int:
    return max(least, 1 << max(0, math.ceil(math.log2(max(n, 1)))))


def _layers(params: Params) -> list[dict[str, jax.Array]]:
    names = sorted(params, key=lambda name: int(name[2:].split("_")[0]))
    return [params[name] for name in names]


def _padded_weights(params: Params) -> list[jax.Array]:
    """[W₁ᵀ, b₁, W₂ᵀ, b₂, …, W_out, b_out], zero-padded to power-of-2 widths (≥ 16 for the
    hidden ones): padded units have zero weights in and out, so they add exact zeros."""
    layers = _layers(params)
    out: list[jax.Array] = []
    for i, layer in enumerate(layers):
        w, b = layer["weight"], layer["bias"]  # [out, in], [out]
        last = i == len(layers) - 1
        rows = _pow2(w.shape[0]) if last else _pow2(w.shape[0], MIN_DOT)
        cols = _pow2(w.shape[1]) if i == 0 else _pow2(w.shape[1], MIN_DOT)
        w = jnp.pad(w, ((0, rows - w.shape[0]), (0, cols - w.shape[1])))
        b = jnp.pad(b, (0, rows - b.shape[0]))
        out += [w if last else w.T, b]  # hidden layers as [in, out] for h @ W
    return out


def _load_policy(weight_refs: tuple, obs_size: int, action_size: int) -> tuple:
    """The weights as the time loop uses them, loaded once: the first layer's rows, the hidden
    layers' matrices, the output layer's rows and biases."""
    first = tuple(weight_refs[0][i, :] for i in range(obs_size))
    hidden = tuple(
        (weight_refs[i][...], weight_refs[i + 1][...]) for i in range(2, len(weight_refs) - 2, 2)
    )
    w_out, b_out = weight_refs[-2], weight_refs[-1]
    output = tuple((w_out[j, :], b_out[j]) for j in range(action_size))
    return first, weight_refs[1][...], hidden, output


def _policy(policy: tuple, obs: tuple, precision: Any = jax.lax.Precision.HIGHEST) -> tuple:
    """μ_θ(o) on a block: obs is a tuple of [B] vectors, the result a tuple of act [B] vectors.

    The first layer is a sum of broadcast products over the few observation entries, the hidden
    layers are dots at `precision` (by default full float32, what the iteration's "highest"
    matmul precision gives the scan), or with one lane a program (B = 1, below Triton's smallest
    dot) products and column sums in float32, the output layer a row reduction per action entry."""
    first, first_bias, hidden_layers, output = policy
    pre = obs[0][:, None] * first[0][None, :]
    for o, row in zip(obs[1:], first[1:], strict=True):
        pre = pre + o[:, None] * row[None, :]
    hidden = jnp.tanh(pre + first_bias[None, :])
    for w, b in hidden_layers:
        if hidden.shape[0] == 1:  # one lane a program: a matrix-vector product, no dot
            units = jnp.sum(hidden, axis=0)  # [1, H] → [H] (Triton has no squeeze of values)
            product = jnp.sum(units[:, None] * w, axis=0)[None, :]
        else:
            product = jnp.dot(hidden, w, precision=precision)
        hidden = jnp.tanh(product + b[None, :])
    return tuple(jnp.sum(hidden * row[None, :], axis=1) + bias for row, bias in output)


def rollouts(
    env: Env,
    params: Params,
    reset_keys: jax.Array,
    branch_times: jax.Array,
    offsets: jax.Array,
    *,
    horizon: int,
    discount: jax.Array | float,
    window: int,
    payoff_discount: jax.Array | float | None = None,
    block: int | None = None,
    num_warps: int | None = None,
    hoist_weights: bool = False,
    dot_precision: str = "ieee",
    interpret: bool | None = None,
) -> RolloutResult:
    """`jax.vmap(rollout.rollout)` over M lanes, as one kernel.

    Args:
      env: an env with a `lane_model()` (`supports(env)`).
      params: policy parameters (shared by the lanes).
      reset_keys: [M] keys of the initial states.
      branch_times: [M, K] branch times t_b (the offset applies in the first one's window).
      offsets: [M, act] perturbation offsets (zeros for a greedy lane).
      horizon, discount, window, payoff_discount: as `rollout.rollout`.
      block: lanes per program: a power of 2 ≥ 16 (the lanes along the vectors, the hidden
        layers as dots), or 1 (one lane a program: the state scalars, the hidden units along the
        vectors, so the warps share the policy's products instead of each doing all the physics
        of a block of lanes; `dot_precision` does not apply). None: `default_block`.
      num_warps: Triton warps per program (None: Triton's default).
      hoist_weights: load the policy weights into registers once, before the time loop, instead
        of from the (L1-cached) refs at every step; more registers per thread.
      dot_precision: the hidden layers' products, one of `DOT_PRECISIONS` (interpreted on a
        CPU, both are float32 products).
      interpret: run the kernel through XLA instead of Triton (default: on a CPU backend).
    Returns:
      A `RolloutResult` with a leading [M] axis (and [M, K] branch fields).
    """
    from jax.experimental import pallas as pl  # imported here: only kernel users need Pallas

    model = lane_model(env)
    interpret = _interpreted(interpret)
    block = default_block(interpret) if block is None else block
    if not valid_block(block):
        raise ValueError(f"block must be {BLOCK_RULE}, got {block}")
    if dot_precision not in DOT_PRECISIONS:
        raise ValueError(f"dot_precision must be one of {DOT_PRECISIONS}, got {dot_precision!r}")
    precision = (
        jax.lax.DotAlgorithmPreset.TF32_TF32_F32_X3
        if dot_precision == "tf32x3" and not interpret
        else jax.lax.Precision.HIGHEST
    )
    num_lanes, num_branches = branch_times.shape
    states = jax.vmap(env.reset)(reset_keys)
    dtype = states.obs.dtype
    obs_size, action_size = states.obs.shape[-1], env.action_size
    lanes = jax.vmap(model.to_lanes)(states)
    leaves, treedef = jax.tree.flatten(lanes)
    is_int = [jnp.issubdtype(leaf.dtype, jnp.integer) or leaf.dtype == bool for leaf in leaves]
    padded = -(-num_lanes // block) * block

    def rows(columns: list[jax.Array], row_dtype) -> jax.Array:  # [R_pad, M_pad]
        matrix = jnp.stack([c.astype(row_dtype) for c in columns] or [jnp.zeros(num_lanes)])
        matrix = matrix.astype(row_dtype)  # the empty case's zeros are the default float
        matrix = jnp.pad(matrix, ((0, _pow2(matrix.shape[0]) - matrix.shape[0]), (0, 0)))
        # extra lanes replay lane 0 (a valid episode, so no NaN), and are dropped at the end
        return jnp.concatenate(
            [matrix, jnp.repeat(matrix[:, :1], padded - num_lanes, axis=1)], axis=1
        )

    float_in = rows([x for x, i in zip(leaves, is_int, strict=True) if not i], dtype)
    int_in = rows([x for x, i in zip(leaves, is_int, strict=True) if i], jnp.int32)
    obs_in = rows(list(states.obs.T), dtype)
    times_in = rows(list(branch_times.T), jnp.int32)
    offsets_in = rows(list(offsets.astype(dtype).T), dtype)
    discount = jnp.asarray(discount, dtype)
    payoff = discount if payoff_discount is None else jnp.asarray(payoff_discount, dtype)
    discounts = jnp.stack([discount, payoff])
    weights = [w.astype(dtype) for w in _padded_weights(params)]
    tables = [_pad_table(jnp.asarray(t)) for t in model.tables]
    num_out = 3 + num_branches * (1 + window * (obs_size + action_size))
    out_rows = _pow2(num_out)

    def kernel(float_ref, int_ref, obs_ref, times_ref, offsets_ref, discounts_ref, *refs):
        weight_refs = refs[: len(weights)]
        table_refs = refs[len(weights) : len(weights) + len(tables)]
        out_ref = refs[-1]
        floats = iter(_rows_of(float_ref, sum(not i for i in is_int)))
        ints = iter(_rows_of(int_ref, sum(is_int)))
        loaded = []
        for leaf, integer in zip(leaves, is_int, strict=True):
            if integer:
                value = next(ints)
                loaded.append(value != 0 if leaf.dtype == bool else value.astype(leaf.dtype))
            else:
                loaded.append(next(floats))
        lane_state = jax.tree.unflatten(treedef, loaded)
        obs = _rows_of(obs_ref, obs_size)
        times = _rows_of(times_ref, num_branches)
        offset = _rows_of(offsets_ref, action_size)
        gamma, gamma_payoff = _rows_of(discounts_ref, 2)
        hoisted = _load_policy(weight_refs, obs_size, action_size) if hoist_weights else None
        zero = jnp.zeros((block,), dtype)
        carry = (
            lane_state,
            obs,
            zero + 1.0,  # alive
            zero,  # discounted return
            zero,  # undiscounted return
            tuple(zero for _ in range(num_branches)),
            jnp.zeros((block,), jnp.int32),  # steps
            tuple(
                tuple(tuple(zero for _ in range(obs_size)) for _ in range(window))
                for _ in range(num_branches)
            ),  # fmt: skip
            tuple(
                tuple(tuple(zero for _ in range(action_size)) for _ in range(window))
                for _ in range(num_branches)
            ),  # fmt: skip
        )

        def body(t, carry):
            state, obs, alive, disc, undisc, branch, steps, w_obs, w_act = carry
            since = tuple(t - time for time in times)
            in_window = tuple((s >= 0) & (s < window) for s in since)
            policy = hoisted or _load_policy(weight_refs, obs_size, action_size)
            mean = _policy(policy, obs, precision)
            action = tuple(
                m + jnp.where(in_window[0], o, 0.0) for m, o in zip(mean, offset, strict=True)
            )
            state, next_obs, reward, done = model.step(state, action, t, table_refs)
            reward = alive * reward
            t_float = t.astype(dtype)
            branch = tuple(
                b + jnp.where(s >= 0, gamma ** s.astype(dtype), 0.0) * reward
                for b, s in zip(branch, since, strict=True)
            )
            w_obs = tuple(_record(w, s, obs, window) for w, s in zip(w_obs, since, strict=True))
            w_act = tuple(_record(w, s, action, window) for w, s in zip(w_act, since, strict=True))
            return (
                state,
                next_obs,
                alive * (1.0 - done.astype(dtype)),
                disc + gamma_payoff**t_float * reward,
                undisc + reward,
                branch,
                steps + (alive > 0).astype(jnp.int32),
                w_obs,
                w_act,
            )

        carry = jax.lax.fori_loop(0, horizon, body, carry)
        _, _, _, disc, undisc, branch, steps, w_obs, w_act = carry
        outputs = [disc, undisc, steps.astype(dtype), *branch]
        outputs += [x for per_branch in w_obs for slot in per_branch for x in slot]
        outputs += [x for per_branch in w_act for slot in per_branch for x in slot]
        rows = jax.lax.broadcasted_iota(jnp.int32, (out_rows, block), 0)
        packed = jnp.full((out_rows, block), -0.0, dtype)
        for r, value in enumerate(outputs):
            packed = jnp.where(rows == r, value[None, :], packed)
        out_ref[...] = packed  # one store (see _rows_of)

    def lane_block(rows_: int):
        return pl.BlockSpec((rows_, block), lambda i: (0, i))

    def whole(array: jax.Array):
        return pl.BlockSpec(array.shape, lambda i: (0,) * array.ndim)

    in_specs = [lane_block(x.shape[0]) for x in (float_in, int_in, obs_in, times_in, offsets_in)]
    in_specs += [whole(discounts)] + [whole(w) for w in weights] + [whole(t) for t in tables]
    compiler_params = None
    if not interpret:
        from jax.experimental.pallas import triton as pltriton

        compiler_params = pltriton.CompilerParams(num_warps=num_warps, num_stages=1)
    out = pl.pallas_call(
        kernel,
        out_shape=jax.ShapeDtypeStruct((out_rows, padded), dtype),
        grid=(padded // block,),
        in_specs=in_specs,
        out_specs=lane_block(out_rows),
        interpret=interpret,
        compiler_params=compiler_params,
    )(float_in, int_in, obs_in, times_in, offsets_in, discounts, *weights, *tables)
    return _unpack(out[:, :num_lanes], num_branches, window, obs_size, action_size)


def _rows_of(ref: Any, count: int) -> tuple:
    """The first `count` rows of a ref's block ([R, B], or [R]) as [B] vectors (or scalars), from
    one load. Each load and store of the kernel is a memory op for Triton's coalescing pass, which
    walks the whole kernel for every one of them: the leg's kernel with a load per state row and a
    store per output row (~200 memory ops) spent ~95 % of its Triton compile there (measured with
    Triton's own pipeline for sm_90 on a CPU, docs/performance.md). The selects are exact: every
    other row contributes −0.0 (x + −0.0 = x for every x, signed zeros included)."""
    block = ref[...]
    rows = jax.lax.broadcasted_iota(jnp.int32, block.shape, 0)
    fill = jnp.zeros((), block.dtype) if jnp.issubdtype(block.dtype, jnp.integer) else -0.0
    picked = (jnp.where(rows == r, block, fill) for r in range(count))
    return tuple(jnp.sum(row, axis=0, dtype=block.dtype) for row in picked)


def _record(slots: tuple, since: jax.Array, values: tuple, window: int) -> tuple:
    """The window record: slot l takes `values` at the step with since == l."""
    return tuple(
        tuple(jnp.where(since == slot, v, old) for v, old in zip(values, slots[slot], strict=True))
        for slot in range(window)
    )


def _pad_table(table: jax.Array) -> jax.Array:
    """A table padded to power-of-2 rows and columns (Triton's block shapes); the lane model
    indexes only the real ones."""
    pads = [(0, _pow2(n) - n) for n in table.shape]
    return jnp.pad(table, pads)


def _unpack(out: jax.Array, k: int, window: int, obs_size: int, act: int) -> RolloutResult:
    lanes = out.shape[1]
    w_obs_start = 3 + k
    w_act_start = w_obs_start + k * window * obs_size
    w_obs = out[w_obs_start:w_act_start].T.reshape(lanes, k, window, obs_size)
    w_act = out[w_act_start : w_act_start + k * window * act].T.reshape(lanes, k, window, act)
    return RolloutResult(
        discounted_return=out[0],
        undiscounted_return=out[1],
        branch_return=out[3 : 3 + k].T,
        steps=out[2].astype(jnp.int32),
        window_obs=w_obs,
        window_actions=w_act,
    )


def lane_rollout_fn(env: Env, params: Params, **settings: Any):
    """`(reset_keys [M], branch_times [M, K], offsets [M, act]) -> RolloutResult` by the kernel:
    the batched counterpart of `jax.vmap(rollout.rollout)` that devine and the line search call."""

    def run(reset_keys, branch_times, offsets):
        return rollouts(env, params, reset_keys, branch_times, offsets, **settings)

    return run
