"""Checks an exported policy against `apply_policy` outside Python, and times the C export.

The C export is compiled with the system C compiler (`cc`, strict C99, warnings as errors)
together with a small harness program: `harness eval` reads float32 observations from stdin and
writes the actions to stdout; `harness bench CALLS` times CALLS calls and prints ns per call
(wall clock and CPU time). The ONNX export runs in onnxruntime. Both are compared with
`apply_policy` in float32 on the same random observations; the error is normwise relative,
max |a − μ| / max |μ| over all samples and action dimensions (an elementwise ratio would blow up
at actions near 0).
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from tdpo_jax.policy import Params, apply_policy, policy_shapes

C_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror")
CONTROL_PERIOD_US = 250.0  # the reference leg's 4 kHz control loop
TOLERANCE = 1e-5  # normwise relative, float32


def random_observations(obs_size: int, samples: int, seed: int = 0, scale: float = 3.0):
    """[samples, obs_size] float32 ~ N(0, scale²): wide enough to saturate some tanh units."""
    rng = np.random.default_rng(seed)
    return (scale * rng.standard_normal((samples, obs_size))).astype(np.float32)


def reference_actions(params: Params, obs: np.ndarray) -> np.ndarray:
    """`apply_policy` in float32 on the CPU."""
    cpu = jax.devices("cpu")[0]
    params32 = jax.tree.map(lambda x: jax.device_put(jnp.asarray(x, jnp.float32), cpu), params)
    return np.asarray(jax.jit(apply_policy)(params32, jax.device_put(obs, cpu)))


def compare(actual: np.ndarray, expected: np.ndarray) -> dict[str, Any]:
    """Max absolute and normwise relative error, and whether it is within TOLERANCE."""
    if actual.shape != expected.shape:
        raise ValueError(f"export gave actions of shape {actual.shape}, expected {expected.shape}")
    error = float(np.max(np.abs(actual.astype(np.float64) - expected)))
    relative = error / max(float(np.max(np.abs(expected))), np.finfo(np.float32).tiny)
    return {
        "samples": int(expected.shape[0]),
        "max_abs_error": error,
        "max_rel_error": relative,
        "within_tolerance": bool(relative <= TOLERANCE),
        "tolerance": TOLERANCE,
    }


def harness_source(name: str) -> str:
    """A C99 main() around NAME(): `eval` (stdin → stdout, float32) or `bench CALLS`."""
    macro = name.upper()
    return f"""/* Test and timing harness for {name} (tdpo_jax.export). */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "{name}.h"

static double elapsed_ns(const struct timespec *t)
{{
    return (double)(t[1].tv_sec - t[0].tv_sec) * 1e9 + (double)(t[1].tv_nsec - t[0].tv_nsec);
}}

int main(int argc, char **argv)
{{
    float obs[{macro}_OBS_SIZE], action[{macro}_ACTION_SIZE];
    if (argc == 2 && strcmp(argv[1], "eval") == 0) {{
        while (fread(obs, sizeof(float), {macro}_OBS_SIZE, stdin) == {macro}_OBS_SIZE) {{
            {name}(obs, action);
            fwrite(action, sizeof(float), {macro}_ACTION_SIZE, stdout);
        }}
        return 0;
    }}
    if (argc == 3 && strcmp(argv[1], "bench") == 0) {{
        long calls = atol(argv[2]), k;
        int i;
        volatile float sink = 0.0f;
        struct timespec wall[2], cpu[2];
        for (i = 0; i < {macro}_OBS_SIZE; ++i) {{
            obs[i] = 0.1f * (float)(i + 1);
        }}
        clock_gettime(CLOCK_MONOTONIC, &wall[0]);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cpu[0]);
        for (k = 0; k < calls; ++k) {{
            obs[k % {macro}_OBS_SIZE] += 1e-6f; /* a new input every call */
            {name}(obs, action);
            sink += action[0];
        }}
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cpu[1]);
        clock_gettime(CLOCK_MONOTONIC, &wall[1]);
        /* ns per call: wall clock, and CPU time (which excludes time spent preempted) */
        printf("%.3f %.3f\\n", elapsed_ns(wall) / (double)calls, elapsed_ns(cpu) / (double)calls);
        return 0;
    }}
    fprintf(stderr, "usage: %s eval < obs.f32 > actions.f32 | %s bench CALLS\\n", argv[0], argv[0]);
    return 2;
}}
"""


def compile_harness(
    c_dir: str | Path, name: str, build_dir: str | Path, compiler: str | None = None
) -> Path:
    """Compiles c_dir/NAME.c with the harness into build_dir/NAME_harness; returns the binary.

    Raises:
      FileNotFoundError: no C compiler on PATH.
      RuntimeError: the compiler rejected the sources (its stderr is in the message).
    """
    compiler = compiler or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise FileNotFoundError("no C compiler (cc or gcc) on PATH; install one or skip the check")
    c_dir, build_dir = Path(c_dir), Path(build_dir)
    harness = build_dir / f"{name}_harness.c"
    harness.write_text(harness_source(name))
    binary = build_dir / f"{name}_harness"
    command = [compiler, *C_FLAGS, f"-I{c_dir}", "-o", str(binary), str(harness)]
    command += [str(c_dir / f"{name}.c"), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{result.stderr}")
    return binary


def run_c(binary: Path, obs: np.ndarray, action_size: int) -> np.ndarray:
    """The compiled policy's actions for `obs` [samples, obs_size] (through `harness eval`)."""
    result = subprocess.run(
        [str(binary), "eval"], input=np.ascontiguousarray(obs, np.float32).tobytes(),
        capture_output=True, check=True,
    )  # fmt: skip
    return np.frombuffer(result.stdout, np.float32).reshape(obs.shape[0], action_size)


def bench_c(binary: Path, calls: int = 100_000, repeats: int = 7) -> dict[str, Any]:
    """ns per call over `repeats` runs of `calls` calls: wall clock and process CPU time.

    On a shared machine the wall clock includes time the process waited for a core; CPU time
    does not, and is what one call costs on a core of its own (a real-time loop's case).
    """
    wall, cpu = [], []
    for _ in range(repeats):
        out = subprocess.run([str(binary), "bench", str(calls)], capture_output=True, check=True)
        wall_ns, cpu_ns = map(float, out.stdout.split())
        wall.append(wall_ns)
        cpu.append(cpu_ns)
    return {
        "calls_per_repeat": calls,
        "repeats": repeats,
        "wall_ns_per_call_median": statistics.median(wall),
        "wall_ns_per_call_min": min(wall),
        "cpu_ns_per_call_median": statistics.median(cpu),
        "cpu_ns_per_call_min": min(cpu),
        "compiler_flags": " ".join(C_FLAGS),
        "cpu_fraction_of_250us_period": statistics.median(cpu) / (CONTROL_PERIOD_US * 1e3),
    }


def run_onnx(path: str | Path, obs: np.ndarray) -> np.ndarray:
    """The ONNX model's actions for `obs` in onnxruntime (CPU)."""
    import onnxruntime

    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["action"], {"obs": np.ascontiguousarray(obs, np.float32)})[0]


def check_export(params: Params, fmt: str, paths: list[Path], samples: int, seed: int = 0):
    """Runs the export outside Python on random observations and compares with apply_policy."""
    obs_size, action_size, _ = policy_shapes(params)
    obs = random_observations(obs_size, samples, seed)
    expected = reference_actions(params, obs)
    if fmt == "c":
        with tempfile.TemporaryDirectory() as build_dir:
            binary = compile_harness(paths[0].parent, paths[0].stem, build_dir)
            actual = run_c(binary, obs, action_size)
    else:
        actual = run_onnx(paths[0], obs)
    return compare(actual, expected)
