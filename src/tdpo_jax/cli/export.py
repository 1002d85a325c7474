"""`python -m tdpo_jax.export`: a policy as C99 or ONNX, checked against apply_policy; the
writers and the check live in `tdpo_jax.export` (`c`, `onnx`, `check`)."""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
from pathlib import Path
from typing import Any, Literal

from tdpo_jax.cli import parse_args, run_or_exit


@dataclasses.dataclass(frozen=True)
class ExportArgs:
    """Export a policy .npz as dependency-free C99 or ONNX, checked against apply_policy."""

    policy: Path
    """Policy .npz (a run's policy.npz or a reference agent; PyTorch layout fc1.weight, …)."""
    format: Literal["c", "onnx"]
    """'c': NAME.h + NAME.c (C99, static const float weights); 'onnx': NAME.onnx (jax2onnx)."""
    out: Path
    """Output directory."""
    name: str = "tdpo_policy"
    """C function and file name (a C identifier); the ONNX model's name and file stem."""
    check: bool = True
    """Run the export outside Python (C: the system cc; ONNX: onnxruntime) on random
    observations and compare with apply_policy (normwise relative error ≤ 1e-5)."""
    check_samples: int = 1000
    """Random observations of the check."""
    bench: bool = False
    """C only: time one call of the compiled function (cc -O2) and print ns per call."""
    json: Path | None = None
    """Write the check (and bench) results as JSON here."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.export`; exits 2 with one line on bad input (a missing
    [export] extra too), 1 on a failed check."""
    from tdpo_jax.export import check as export_check
    from tdpo_jax.files import write_atomic

    args = parse_args(ExportArgs, argv, "python -m tdpo_jax.export", ExportArgs.__doc__)
    params, paths = run_or_exit(lambda: _export(args), also=(ImportError,))
    results: dict = {"policy": str(args.policy), "format": args.format}
    results["files"] = [str(path) for path in paths]
    if args.check:
        results["check"] = check = export_check.check_export(
            params, args.format, paths, args.check_samples
        )
        print(
            f"check on {check['samples']} random observations: max |Δaction| "
            f"{check['max_abs_error']:.3g}, normwise relative {check['max_rel_error']:.3g} "
            f"({'ok' if check['within_tolerance'] else 'FAILED'}, tolerance {check['tolerance']:g})"
        )
    if args.bench:
        with tempfile.TemporaryDirectory() as build_dir:
            binary = export_check.compile_harness(args.out, args.name, build_dir)
            results["bench"] = bench = export_check.bench_c(binary)
        print(
            f"one call ({bench['compiler_flags']}): CPU time {bench['cpu_ns_per_call_median']:.0f}"
            f" ns median (min {bench['cpu_ns_per_call_min']:.0f}), wall clock "
            f"{bench['wall_ns_per_call_median']:.0f} ns; "
            f"{100 * bench['cpu_fraction_of_250us_period']:.2f}% of a 250 µs (4 kHz) period"
        )
    if args.json is not None:
        write_atomic(args.json, json.dumps(results, indent=2))
    if args.check and not results["check"]["within_tolerance"]:
        sys.exit(1)


def _export(args: ExportArgs) -> tuple[Any, list[Path]]:
    """Checks the arguments and the output paths, writes the export; returns (params, files)."""
    from tdpo_jax.export import export_policy
    from tdpo_jax.export.c import check_name
    from tdpo_jax.policy import check_finite, load_policy, policy_shapes
    from tdpo_jax.rundir.directory import check_output_dir, check_output_file

    if not args.policy.is_file():
        raise FileNotFoundError(f"policy file {str(args.policy)!r} does not exist")
    if args.bench and args.format != "c":
        raise ValueError("--bench times the C export; use it with --format c")
    if args.check_samples < 1:
        raise ValueError(f"--check-samples must be ≥ 1, got {args.check_samples}")
    check_name(args.name)  # the C function's name; for ONNX the model's and the file's
    params = load_policy(args.policy)
    check_finite(params, f"policy {str(args.policy)!r}")  # refused by both formats, first
    if args.json is not None:
        check_output_file(args.json, "--json")  # before any work
    check_output_dir(args.out, "--out")
    paths = export_policy(params, args.format, args.out, args.name)
    obs_size, action_size, hidden = policy_shapes(params)
    sizes = " → ".join(str(w) for w in (obs_size, *hidden, action_size))
    print(f"exported {args.policy} ({sizes}) as {', '.join(str(p) for p in paths)}")
    return params, paths
