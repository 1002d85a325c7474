"""Where a scan step's time goes on the device: kernels per step, their busy time, the gaps.

The leg's batched step costs ~80-90 µs on an H100 whatever the lane count (BENCHMARKS.md), far
above its arithmetic. This traces one short raw rollout (504 lanes, `--steps` steps, greedy, the
fused physics) with JAX's profiler per variant of the Newton loop and reads the device's events
from the Perfetto trace: kernels launched per env step, the summed kernel time per step ("busy"),
the span per step, and what is left between kernels ("gap": launches, loop predicates, copies);
the kernels that take the most time, and the device-to-host copies (a loop predicate read back).
A step that is mostly gap wants fewer kernels; one that is mostly busy wants less work in them.

    python experiments/gpu/step_profile.py --out DIR --loops scan scan2 while

JSON (step_profile.json) is rewritten after each variant; XLA_FLAGS (e.g. CUDA graphs) apply to
the whole process and are recorded. On a CPU it profiles the CPU client's thunks (a smoke test).
`--hlo` also saves each variant's optimised program (hlo_<name>.txt.gz) and counts its copy
instructions per computation: the profile's loop-carried copies (`memcpy32_post`) are inserted by
XLA, and the program says which loop's carry they belong to.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import os
import tempfile
from pathlib import Path

import jax
from kernel_campaign import batch_inputs, policy_for, results_file, scan_fn  # beside this file

from tdpo_jax import envs, for_env


def copy_sites(hlo: str) -> dict[str, int]:
    """Copy instructions (`copy(`, `copy-start(`) per computation of an optimised HLO module, most
    first: a while body's copies are its carry's."""
    sites = collections.Counter()
    computation = "?"
    for line in hlo.splitlines():
        if line and not line.startswith((" ", "}")) and "{" in line:  # a computation's header
            computation = line.split("(")[0].replace("ENTRY", "").strip().split(" ")[0]
        elif " copy(" in line or " copy-start(" in line:
            sites[computation] += 1
    return dict(sites.most_common(20))


def trace_events(fn, *args) -> list[dict]:
    """The Perfetto trace events of one call of `fn(*args)` (compiled and run once before)."""
    jax.block_until_ready(fn(*args))
    with tempfile.TemporaryDirectory() as log_dir:
        with jax.profiler.trace(log_dir, create_perfetto_trace=True):
            jax.block_until_ready(fn(*args))
        (path,) = Path(log_dir).rglob("perfetto_trace.json.gz")
        trace = json.loads(gzip.decompress(path.read_bytes()))
    return trace["traceEvents"] if isinstance(trace, dict) else trace


def device_events(events: list[dict]) -> tuple[list[dict], str]:
    """The complete ("X") events that ran on the accelerator, and where they were found: a GPU's
    process ("/device:GPU:0"), else the CPU client's threads (a CPU run)."""
    names = {e["pid"]: e["args"]["name"] for e in events
             if e.get("ph") == "M" and e.get("name") == "process_name"}  # fmt: skip
    threads = {(e["pid"], e.get("tid")): e["args"]["name"] for e in events
               if e.get("ph") == "M" and e.get("name") == "thread_name"}  # fmt: skip
    complete = [e for e in events if e.get("ph") == "X" and "dur" in e]
    device = {pid for pid, name in names.items() if name.startswith("/device:")}
    if device:
        return [e for e in complete if e["pid"] in device], "device process"
    client = {key for key, name in threads.items() if "PjRtCpuClient" in name}
    kept = [e for e in complete if (e["pid"], e.get("tid")) in client]
    return [e for e in kept if not e["name"].startswith(("end:", "$"))], "CPU client threads"


def summarise(events: list[dict], steps: int) -> dict:
    """Per-step kernel count, busy and span (µs), the top kernels by time, copies."""
    if not events:
        return {"events": 0}
    start = min(e["ts"] for e in events)
    end = max(e["ts"] + e["dur"] for e in events)
    busy = sum(e["dur"] for e in events)
    by_name = collections.Counter()
    counts = collections.Counter()
    for e in events:
        by_name[e["name"]] += e["dur"]
        counts[e["name"]] += 1
    copies = [e for e in events if "copy" in e["name"].lower()]  # memcpy and XLA's copies
    return {
        "events": len(events),
        "kernels_per_step": len(events) / steps,
        "busy_us_per_step": busy / steps,
        "span_us_per_step": (end - start) / steps,
        "gap_us_per_step": (end - start - busy) / steps,
        "copies_per_step": len(copies) / steps,
        "top": [
            {"name": name[:80], "us_per_step": t / steps, "per_step": counts[name] / steps}
            for name, t in by_name.most_common(12)
        ],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="step_profile")
    parser.add_argument("--lanes", type=int, default=504)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--loops", nargs="+", default=["scan", "scan2", "scan3", "while"])
    parser.add_argument("--tag", default="", help="suffix of every entry's name")
    parser.add_argument("--scan-unroll", type=int, default=1, help="time steps per scan trip")
    parser.add_argument("--hlo", action="store_true", help="save the optimised programs too")
    args = parser.parse_args()
    _, save = results_file(Path(args.out) / "step_profile.json")
    flags = os.environ.get("XLA_FLAGS", "")
    for loop in args.loops:
        env = envs.make("leg", fused_loop=loop)
        config, _ = for_env(env)
        fn = scan_fn(env, policy_for(env, 3000.0), args.steps, config.window, args.scan_unroll)
        inputs = batch_inputs(env, args.lanes, args.steps, config.window)
        program = fn.lower(*inputs).compile()  # once, for the trace and for --hlo
        where = "none"
        try:
            events, where = device_events(trace_events(program, *inputs))
            entry = summarise(events, args.steps)
        except Exception as error:  # a profiler that cannot start here: say so, go on
            entry = {"error": f"{type(error).__name__}: {error}"[:300]}
        name = f"profile_{loop}" + (f"_{args.tag}" if args.tag else "")
        if args.hlo:
            hlo = program.as_text()
            (Path(args.out) / f"hlo_{name}.txt.gz").write_bytes(gzip.compress(hlo.encode()))
            entry["copy_sites"] = copy_sites(hlo)
        save(name, {**entry, "found_in": where, "lanes": args.lanes, "steps": args.steps,
                    "xla_flags": flags, "scan_unroll": args.scan_unroll})  # fmt: skip


if __name__ == "__main__":
    main()
