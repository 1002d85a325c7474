"""The Triton compile of the rollout kernel, timed on this CPU: where a GPU's ~100 s compile goes.

On a GPU, Pallas hands each kernel's Triton module to Triton's compiler (TTIR → TTGIR → LLVM IR →
PTX → cubin) when the program is compiled; BENCHMARKS.md has the leg kernel's raw program at
~100 s there against the scan's 25 s. None of that needs a GPU: this script lowers the kernel for
CUDA here (JAX's cross-platform lowering), keeps the Triton module Pallas builds for it, and runs
the module through Triton's own pipeline for an sm_90 target (H100/H200) in a child process with
MLIR's pass timing, printing a table of stage times, the passes that took ≥ 0.05 s and the
kernel's memory ops, and writing JSON. Needs the `triton` package in a folder of its own (not a
dependency of the project; its wheel is 150 MB):

    python -m pip install --no-deps --target .triton triton==3.3.1
    python experiments/triton_compile_cpu.py --triton-site .triton \\
        --json experiments/results/triton_compile_cpu.json

Caveats: Triton 3.3.1 is not the Triton inside jaxlib's CUDA plugin (XLA's pinned fork), so the
times here are not the GPU's; the passes are the same ones (XLA's sm_90 pipeline runs
TritonGPUCoalesce too). The Triton module is caught through a private JAX function
(`jax._src.pallas.triton.lowering.lower_jaxpr_to_triton_module`, jax 0.10).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STAGES = ("ttir", "ttgir", "llir", "ptx", "cubin")
PASS_LINE = re.compile(r"^\s*[\d.]+ \(\s*[\d.]+%\)\s+([\d.]+) \(\s*[\d.]+%\)\s+(\S.*)$")


def triton_modules(env_name: str, warps: int, horizon: int, lanes: int) -> list[str]:
    """The Triton modules (text, no debug info) of one raw kernel rollout of `env_name`."""
    import jax
    from jax._src.pallas.triton import lowering

    from tdpo_jax import envs, for_env, rollout_kernel
    from tdpo_jax.policy import init_policy

    caught: list[str] = []
    lower = lowering.lower_jaxpr_to_triton_module

    def catching(*args, **kwargs):
        result = lower(*args, **kwargs)
        caught.append(result.module.operation.get_asm(enable_debug_info=False))
        return result

    env = envs.make(env_name)
    config, _ = for_env(env)
    params = init_policy(jax.random.PRNGKey(0), env.observation_size, env.action_size)
    keys = jax.random.split(jax.random.PRNGKey(1), lanes)
    times = jax.numpy.zeros((lanes, 1), jax.numpy.int32)
    offsets = jax.numpy.zeros((lanes, env.action_size))

    def run(keys, times, offsets):
        return rollout_kernel.rollouts(env, params, keys, times, offsets, horizon=horizon,
                                       discount=0.999, window=config.window, block=1,
                                       num_warps=warps, interpret=False)  # fmt: skip

    lowering.lower_jaxpr_to_triton_module = catching
    try:
        jax.jit(run).trace(keys, times, offsets).lower(lowering_platforms=("cuda",))
    finally:
        lowering.lower_jaxpr_to_triton_module = lower
    return caught


def kernel_tree() -> str:
    """The commit of the checkout whose tdpo_jax this process imports (PYTHONPATH may point at an
    older worktree's src/ to time a kernel before a change), with "+" where it has changes."""
    import tdpo_jax

    folder = Path(tdpo_jax.__file__).parent
    git = ["git", "-C", str(folder)]
    commit = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(
        [*git, "status", "--porcelain", "--untracked-files=no", "."], capture_output=True, text=True
    )
    return commit.stdout.strip() + ("+" if dirty.stdout.strip() else "")


def memory_ops(module: str) -> dict[str, int]:
    """Loads and stores in a Triton module's text (each one a walk of the kernel by Coalesce)."""
    return {op: module.count(f"tt.{op} ") for op in ("load", "store")}


def compile_in_child(module: str, warps: int, triton_site: str) -> dict:
    """Stage and pass times of Triton compiling `module` for sm_90, in a child process (Triton's
    MLIR and jaxlib's stay in separate processes)."""
    with tempfile.NamedTemporaryFile("w", suffix=".ttir", delete=False) as file:
        file.write(module)
    env = {**os.environ, "PYTHONPATH": triton_site, "MLIR_ENABLE_TIMING": "1"}
    child = subprocess.run(
        [sys.executable, __file__, "--child", file.name, "--warps", str(warps)],
        env=env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    os.unlink(file.name)
    if child.returncode != 0:
        raise RuntimeError(f"Triton's compile failed:\n{child.stderr[-2000:]}")
    result = json.loads(child.stdout.strip().splitlines()[-1])
    passes: dict[str, float] = {}
    for line in child.stderr.splitlines():
        match = PASS_LINE.match(line)
        if match and match.group(2) not in ("Total", "Rest") and float(match.group(1)) >= 0.05:
            passes[match.group(2)] = passes.get(match.group(2), 0.0) + float(match.group(1))
    result["passes_s"] = dict(sorted(passes.items(), key=lambda kv: -kv[1]))
    return result


def child(path: str, warps: int) -> None:
    """Compile the TTIR at `path` through Triton's CUDA stages for sm_90; print stage times."""
    from triton._C.libtriton import ir
    from triton.backends.compiler import GPUTarget
    from triton.compiler import compiler

    backend = compiler.make_backend(GPUTarget("cuda", 90, 32))
    options = backend.parse_options({"num_warps": warps, "num_stages": 1})
    context = ir.context()
    ir.load_dialects(context)
    backend.load_dialects(context)
    source = ir.parse_mlir_module(path, context)
    source.context = context
    stages: dict = {}
    backend.add_stages(stages, options)
    metadata: dict = {}
    seconds = {}
    for name, stage in stages.items():
        start = time.perf_counter()
        source = stage(source, metadata)
        seconds[name] = time.perf_counter() - start
    print(json.dumps({"stages_s": seconds, "total_s": sum(seconds.values()),
                      "cubin_bytes": len(source)}))  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--triton-site", help="folder holding the triton package")
    parser.add_argument("--envs", nargs="+", default=["leg", "pendulum"])
    parser.add_argument("--warps", nargs="+", type=int, default=[1, 4])
    parser.add_argument("--horizon", type=int, default=8000)
    parser.add_argument("--lanes", type=int, default=504)
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return child(args.child, args.warps[0])
    if not args.triton_site or not Path(args.triton_site, "triton").is_dir():
        parser.error(
            f"--triton-site must be a folder holding the triton package, got "
            f"{args.triton_site!r} (the module docstring says how to make one)"
        )
    results = {"triton": "3.3.1 (standalone, sm_90 target)", "entries": []}
    if args.json and args.json.exists():  # earlier runs (another tree's) stay beside this one's
        results = json.loads(args.json.read_text())
    tree = kernel_tree()
    print(f"{'env':10} {'warps':>5} {'loads':>5} {'stores':>6} "
          + " ".join(f"{s:>6}" for s in STAGES) + f" {'total s':>8}  top pass")  # fmt: skip
    for env_name in args.envs:
        for warps in args.warps:
            for module in triton_modules(env_name, warps, args.horizon, args.lanes):
                entry = {"env": env_name, "warps": warps, "tree": tree, **memory_ops(module),
                         **compile_in_child(module, warps, args.triton_site)}  # fmt: skip
                results["entries"].append(entry)
                top = next(iter(entry["passes_s"].items()), ("", 0.0))
                print(
                    f"{env_name:10} {warps:>5} {entry['load']:>5} {entry['store']:>6} "
                    + " ".join(f"{entry['stages_s'].get(s, 0.0):6.2f}" for s in STAGES)
                    + f" {entry['total_s']:8.2f}  {top[0]} {top[1]:.2f} s",
                    flush=True,
                )
                if args.json:
                    args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
