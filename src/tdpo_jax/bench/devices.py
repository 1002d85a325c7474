"""The bench's device-scaling rows: a sweep and one run on 1, 2, 4, 8 … local devices.

* sweep (weak scaling: "8× the seeds in the same wall time"): on d devices, S·d seeds (S per
  device) run one TDPO iteration as one program, split by `sharding.shard_lanes`; scaling
  efficiency = (env steps/s on d devices) / (d × env steps/s on one).
* one run (strong scaling): one iteration of a single run whose DeVine and line-search rollouts
  are split over d devices (`TDPOConfig.lane_devices`); speedup = time on one / time on d.

Every count is measured in the same process, after the one-device baseline (always included).
Inputs are placed on the devices before timing, so a timed call moves no data. Each row also checks
its numbers against one device: a sweep's first S seeds must be the same bits (each device runs
the one-device program on a block of the same size), one run's new policy the same to rounding.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np
from jax.flatten_util import ravel_pytree

from tdpo_jax import envs, sharding
from tdpo_jax.bench import timed
from tdpo_jax.config import for_env
from tdpo_jax.iteration import init_train_state, make_iteration, steps_per_iteration
from tdpo_jax.sweep import stack_lanes


def device_counts(asked: tuple[int, ...]) -> list[int]:
    """The asked counts in increasing order with the one-device baseline first.

    Raises:
      ValueError: a count is not in 1 … the number of local devices.
    """
    for count in asked:
        sharding.lane_mesh(count)  # raises naming the count and the valid range
    return sorted({1, *asked})


def sweep_over_devices(
    env_name: str,
    overrides: dict[str, Any],
    settings: dict[str, Any],
    seeds_per_device: int,
    counts: list[int],
    repeats: int,
) -> list[dict[str, Any]]:
    """One sweep iteration of `seeds_per_device`·d seeds on each device count d."""
    env = envs.make(env_name, **overrides)
    config, base = for_env(env, **settings)
    per_iteration = steps_per_iteration(config, env.action_size)
    iteration = jax.vmap(make_iteration(env, config))

    def init(key: jax.Array, hparams: Any) -> Any:
        return init_train_state(env, config, key, hparams)

    rows, baseline = [], None
    for count in counts:
        mesh = sharding.lane_mesh(count)
        lanes = seeds_per_device * count
        keys, hparams = stack_lanes([{"seed": seed} for seed in range(lanes)], base)
        placed = sharding.place_lanes((jax.jit(jax.vmap(init))(keys, hparams), hparams), mesh)
        program = sharding.shard_lanes(iteration, mesh)
        compile_s, run_s = timed(program, *placed, repeats=repeats)
        # The first seeds are the baseline's, on blocks of the same size: the same bits.
        outputs = jax.device_get(program(*placed))
        baseline = outputs if baseline is None else baseline
        same = jax.tree.map(lambda a, b: np.array_equal(a[:seeds_per_device], b), outputs, baseline)
        rows.append(
            {"env": env_name, "kind": "sweep", "devices": count, "lanes": lanes,
             "iteration_s": run_s, "compile_s": compile_s,
             "train_env_steps_per_s": lanes * per_iteration / run_s,
             "same_bits_as_one_device": all(jax.tree.leaves(same))}
        )  # fmt: skip
    one = rows[0]["train_env_steps_per_s"]
    for row in rows:
        row["scaling_efficiency"] = row["train_env_steps_per_s"] / (row["devices"] * one)
    return rows


def one_run_over_devices(
    env_name: str,
    overrides: dict[str, Any],
    settings: dict[str, Any],
    counts: list[int],
    repeats: int,
) -> list[dict[str, Any]]:
    """One iteration of one run, its rollouts split over each device count d."""
    env = envs.make(env_name, **overrides)
    rows, baseline = [], None
    for count in counts:
        config, hparams = for_env(env, **settings, lane_devices=count)
        hparams = jax.tree.map(jax.numpy.asarray, hparams)
        state = init_train_state(env, config, jax.random.PRNGKey(0), hparams)
        iteration = jax.jit(make_iteration(env, config))
        compile_s, run_s = timed(iteration, state, hparams, repeats=repeats)
        per_iteration = steps_per_iteration(config, env.action_size)
        # Split lanes reduce in another order: the new policy agrees to rounding, not bits.
        params = ravel_pytree(jax.device_get(iteration(state, hparams)[0].params))[0]
        baseline = params if baseline is None else baseline
        rows.append(
            {"env": env_name, "kind": "one run", "devices": count, "lanes": 1,
             "iteration_s": run_s, "compile_s": compile_s,
             "train_env_steps_per_s": per_iteration / run_s,
             "params_max_abs_diff": float(np.max(np.abs(params - baseline)))}
        )  # fmt: skip
    one = rows[0]["iteration_s"]
    for row in rows:
        row["speedup_over_one_device"] = one / row["iteration_s"]
        row["scaling_efficiency"] = row["speedup_over_one_device"] / row["devices"]
    return rows


def format_rows(rows: list[dict[str, Any]]) -> list[str]:
    """Table lines of the device-scaling rows."""
    lines = [
        "devices: a sweep (seeds per device fixed) and one run (its rollouts split), "
        "efficiency against one device",
        f"{'env':<18}{'solver':>8}{'kind':>9}{'devices':>9}{'lanes':>7}{'iteration s':>13}"
        f"{'steps/s':>12}{'efficiency':>12}  against one device",
    ]
    for r in rows:
        check = (
            f"same bits: {r['same_bits_as_one_device']}"
            if r["kind"] == "sweep"
            else f"max |Δθ| {r['params_max_abs_diff']:.2g}"
        )
        lines.append(
            f"{r['env']:<18}{r['solver']:>8}{r['kind']:>9}{r['devices']:>9}{r['lanes']:>7}"
            f"{r['iteration_s']:>13.4g}{r['train_env_steps_per_s']:>12.4g}"
            f"{r['scaling_efficiency']:>12.3f}  {check}"
        )
    return lines
