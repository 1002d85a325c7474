"""Why the rollout kernel is slow on a GPU: agreement at full precision, per-step cost split.

The first GPU run (experiments/results/kernel_h200/, H200) measured the leg kernel at 90.9 µs a
step (504 lanes, T 8000) against the scan's 65.2, and its returns 38 % away from the scan's. That
scan ran at JAX's default matmul precision (TF32 on the GPU) and the kernel at full float32, so
this probe first repeats the agreement with both at "highest" (and the scan at the default, to
show the TF32 drift), then times what a step is made of: the pendulum (the policy and a trivial
physics), the leg, and the leg with its Newton loop capped at one iteration. Run under Nsight
Compute (experiments/gpu/run_probe.sh), `--sections profile` launches each kernel once so that
ncu reports its registers, spills, instructions and stall reasons.

JSON (kernel_probe.json) is written after every measurement; `--small` runs toy sizes on a CPU.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import numpy as np
from kernel_campaign import (  # beside this file
    batch_inputs,
    kernel_fn,
    policy_for,
    rel,
    results_file,
    scan_fn,
    timed,
)

from tdpo_jax import envs, for_env


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="kernel_probe")
    parser.add_argument("--small", action="store_true")
    parser.add_argument("--sections", nargs="+", default=["agreement", "split"])
    args = parser.parse_args()
    _, save = results_file(Path(args.out) / "kernel_probe.json")

    lanes = 64 if args.small else 504
    horizon = 40 if args.small else 8000
    cases = [("leg", {}), ("pendulum", {}), ("leg", {"fused_iterations": 1})]
    for name, options in cases:
        env = envs.make(name, **options)
        label = name + "".join(f"_{k}{v}" for k, v in options.items())
        window = min(for_env(env)[0].window, horizon // 4)
        params = policy_for(env, 300.0 if name == "pendulum" else 3000.0)
        inputs = batch_inputs(env, lanes, horizon, window)
        kernel = kernel_fn(env, params, horizon, window, block=32, warps=4)
        if "profile" in args.sections:  # one launch each for ncu (compiles come from the cache)
            jax.block_until_ready(kernel(*inputs))
            print("profiled", label, flush=True)
            continue
        if "agreement" in args.sections and not options:
            with jax.default_matmul_precision("highest"):
                ref, _, scan_s = timed(scan_fn(env, params, horizon, window), *inputs, repeats=1)
                got, first, kernel_s = timed(kernel, *inputs, repeats=1)
            # the same scan at JAX's default precision (TF32 matrix products on the GPU)
            tf32 = scan_fn(env, params, horizon, window)(*inputs)
            save(f"agreement_{label}", {
                "lanes": lanes, "horizon": horizon,
                "kernel_vs_scan_highest": {
                    "discounted": rel(ref.discounted_return, got.discounted_return),
                    "branch": rel(ref.branch_return, got.branch_return),
                    "window_obs": rel(ref.window_obs, got.window_obs),
                    "steps_equal": bool(np.array_equal(ref.steps, got.steps)),
                },
                "scan_default_vs_scan_highest": {
                    "discounted": rel(ref.discounted_return, tf32.discounted_return),
                    "branch": rel(ref.branch_return, tf32.branch_return),
                    "window_obs": rel(ref.window_obs, tf32.window_obs),
                },
                "scan_us_per_step": 1e6 * scan_s / horizon,
                "kernel_us_per_step": 1e6 * kernel_s / horizon,
                "kernel_compile_s": first - kernel_s,
            })  # fmt: skip
        elif "split" in args.sections:
            with jax.default_matmul_precision("highest"):
                _, first, kernel_s = timed(kernel, *inputs, repeats=1)
            save(f"split_{label}", {
                "lanes": lanes, "horizon": horizon,
                "kernel_us_per_step": 1e6 * kernel_s / horizon,
                "kernel_compile_s": first - kernel_s,
            })  # fmt: skip


if __name__ == "__main__":
    main()
