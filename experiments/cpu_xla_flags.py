"""The fused leg's CPU step under XLA's CPU flags, each in a fresh process (issue 16, item 5).

Each variant runs `python -m tdpo_jax.bench --sections raw` for the leg at 64 lanes with one set of
`XLA_FLAGS` (the flags apply to both physics, so the fused/MJX ratio of a row is measured in one
run, one process); the table and `experiments/results/cpu_xla_flags.json` are written after every
variant, so a cut-off run keeps what it measured. Run it on a quiet machine: at 64 lanes a step is
~100 µs of kernel dispatch, and any other job on the cores shows up in it.

    python experiments/cpu_xla_flags.py                      # every variant below
    python experiments/cpu_xla_flags.py --only none multi_output_fusion
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

VARIANTS = {  # the flags this jaxlib (0.10.2) accepts that could touch a small CPU step
    "none": "",
    "fast_runtime_preset": "--xla_cpu_opt_preset=CPU_OPT_PRESET_FAST_RUNTIME",
    "no_fusion_emitters": "--xla_cpu_use_fusion_emitters=false",
    "single_thread_eigen": "--xla_cpu_multi_thread_eigen=false",
    "region_analysis": "--xla_cpu_copy_insertion_use_region_analysis=true",
    "no_xnnpack": "--xla_cpu_use_xnnpack=false",
    "xnn_graph_fusion": "--xla_cpu_experimental_xnn_graph_fusion_mode=XNN_GRAPH_FUSION_MODE_GREEDY",
    "vector_width_512": "--xla_cpu_prefer_vector_width=512",
    "fast_math": "--xla_cpu_enable_fast_math=true",  # changes rounding: a reading, not a default
}


def measure(flags: str, lanes: int, steps: int, repeats: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.json"
        command = [
            sys.executable, "-m", "tdpo_jax.bench", "--envs", "leg", "--lanes", str(lanes),
            "--raw-steps", str(steps), "--raw-settle-steps", "1600", "--repeats", str(repeats),
            "--solvers", "fused", "mjx", "--sections", "raw", "--rollouts", "scan",
            "--json", str(out),
        ]  # fmt: skip
        env = dict(os.environ, XLA_FLAGS=flags)
        run = subprocess.run(command, env=env, capture_output=True, text=True)
        if run.returncode != 0:
            return {"error": run.stderr.strip().splitlines()[-1:]}
        rows = json.loads(out.read_text())["raw"]
    latency = {row["solver"]: row["step_latency_us"] for row in rows if row["lanes"] == lanes}
    return {
        "fused_us": latency["fused"],
        "mjx_us": latency["mjx"],
        "fused_over_mjx": latency["mjx"] / latency["fused"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", choices=sorted(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--lanes", type=int, default=64)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("experiments/results/cpu_xla_flags.json"))
    args = parser.parse_args()
    results = {"lanes": args.lanes, "steps": args.steps, "load_before": os.getloadavg()[0]}
    print(f"{'variant':26} {'fused µs':>9} {'MJX µs':>9} {'ratio':>6}")
    for name in args.only:
        row = {"xla_flags": VARIANTS[name], **measure(VARIANTS[name], args.lanes, args.steps,
                                                      args.repeats)}  # fmt: skip
        results[name] = row
        args.out.write_text(json.dumps(results, indent=2))
        if "error" in row:
            print(f"{name:26} error: {row['error']}")
        else:
            print(f"{name:26} {row['fused_us']:9.1f} {row['mjx_us']:9.1f} "
                  f"{row['fused_over_mjx']:6.2f}")  # fmt: skip
    results["load_after"] = os.getloadavg()[0]
    args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
