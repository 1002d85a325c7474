"""Throughput of the MJX leg: raw env steps/s and per-batched-step latency (issue 3;
docs/performance.md#leg-physics-timings).

For each MJX solver budget (LegConfig.solver_iterations / solver_ls_iterations / solver_tolerance)
and batch size B, one jitted `lax.scan` of `--steps` vmapped `env.step`s runs B episodes of `leg`
(4 kHz, one inner step per env step) or `leg_100hz` (40 inner steps per env step) under the test
binaries' joint-space PD command (docs/leg.md#registered-variants), so the leg drops, lands and
stands: the contact solver sees the states that training sees. Timed after a warm-up call (compile
excluded), median of `--repeats`, starting from states that have already fallen and landed
(`--settle-time` s of the PD command), so the contact solver is timed. Each budget's agreement with
MuJoCo's C engine (float64, `leg_c_engine.max_deviation`: max |Δqpos|, |Δqvel| over two open-loop
drops with impact) is measured alongside, so a faster budget that breaks the physics shows up in the
same table.

Usage:
  python experiments/bench_env.py --batch 1 64 256 --json experiments/results/bench_env_cpu.json
Prints a table and writes JSON (device kind and name included).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

# (iterations, ls_iterations, tolerance): MuJoCo's default first, then reduced budgets.
SETTINGS = [(100, 50, 1e-8), (8, 4, 1e-8), (6, 3, 1e-8), (4, 4, 1e-8), (8, 4, 1e-6), (1, 1, 1e-8)]
PD_TARGET = (-np.pi / 4, -np.pi / 2)  # a crouched stand (the simplified reward's posture target)


def pd_action(obs: jax.Array) -> jax.Array:
    """jointspace_pd of the reference's test binaries: −1.25(θ − a) − 0.05·ω̃ (SimIF.cpp:1229)."""
    return -1.25 * (obs[:2] - jnp.asarray(PD_TARGET, obs.dtype)) - 0.05 * obs[2:]


def make_env(name: str, setting: tuple):
    from tdpo_jax import envs

    iterations, ls_iterations, tolerance = setting
    return envs.make(
        name,
        physics="mjx",
        solver_iterations=iterations,
        solver_ls_iterations=ls_iterations,
        solver_tolerance=tolerance,
    )


def run_steps(env, states, steps: int):
    """`steps` vmapped env steps under the PD command from `states` [B]; (states, rewards)."""

    def step(s, _):
        s = jax.vmap(env.step)(s, jax.vmap(pd_action)(s.obs))
        return s, s.reward

    return jax.lax.scan(step, states, None, length=steps)


def settled_states(name: str, batch: int, settle_time: float):
    """B episodes of `name` after `settle_time` s under the PD command (default budget).

    Timing from reset would time the ≈0.2 s of free fall, where the solver has no contact to
    resolve and every budget is equally fast; from here on the leg is on the ground.
    """
    env = make_env(name, SETTINGS[0])
    steps = max(1, round(settle_time * env.config.outer_rate))
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    settle = jax.jit(lambda k: run_steps(env, jax.vmap(env.reset)(k), steps)[0])
    return jax.block_until_ready(settle(keys))


def time_env(name: str, setting: tuple, states, steps: int, repeats: int) -> dict:
    """Median wall time of `steps` batched env steps from `states` (compile excluded)."""
    env = make_env(name, setting)
    run = jax.jit(lambda s: run_steps(env, s, steps))
    batch = int(states.obs.shape[0])
    start = time.perf_counter()
    jax.block_until_ready(run(states))
    compile_s = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(run(states))
        times.append(time.perf_counter() - start)
    wall = statistics.median(times)
    inner = env.config.inner_per_outer
    contact = np.asarray(out[0].metrics["foot_z"]) < 0.01
    iterations, ls_iterations, tolerance = setting
    return {
        "env": name,
        "iterations": iterations,
        "ls_iterations": ls_iterations,
        "tolerance": tolerance,
        "batch": batch,
        "steps": steps,
        "compile_s": compile_s,
        "latency_ms": 1e3 * wall / steps,  # one batched env step (all B lanes)
        "env_steps_per_s": batch * steps / wall,
        "physics_steps_per_s": batch * steps * inner * env.config.physics_per_inner / wall,
        "finite": bool(np.all(np.isfinite(np.asarray(out[1])))),
        "mean_reward": float(np.mean(np.asarray(out[1]))),
        "fraction_foot_on_ground": float(np.mean(contact)),
    }


def agreement(setting: tuple, steps: int) -> dict:
    """Float64 max deviation of MJX (this budget) from the converged C engine, two drops."""
    # MuJoCo's C engine as the reference is test support (tests/support/leg_c_engine.py).
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from support.leg_c_engine import max_deviation

    from tdpo_jax import envs

    iterations, ls_iterations, tolerance = setting
    with jax.enable_x64(True):
        env = envs.make(
            "leg",
            physics="mjx",
            solver_iterations=iterations,
            solver_ls_iterations=ls_iterations,
            solver_tolerance=tolerance,
        )
        devs = [max_deviation(env, steps, seed) for seed in (0, 1)]
    return {
        "agreement_steps": steps,
        "max_abs_qpos": max(d["max_abs_qpos"] for d in devs),
        "max_abs_qvel": max(d["max_abs_qvel"] for d in devs),
    }


def device_info() -> dict:
    device = jax.devices()[0]
    info = {"platform": device.platform, "device_kind": device.device_kind,
            "jax": jax.__version__, "host": platform.node(), "cpu_count": _cpu_count()}  # fmt: skip
    if device.platform == "gpu":
        try:
            info["nvidia_smi"] = subprocess.run(
                ["nvidia-smi", "--query-gpu=name,memory.total,driver_version", "--format=csv"],
                capture_output=True, text=True, check=True,
            ).stdout.strip()  # fmt: skip
        except (OSError, subprocess.CalledProcessError) as error:
            info["nvidia_smi"] = f"unavailable: {error}"
    return info


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", nargs="+", default=["leg", "leg_100hz"])
    parser.add_argument("--batch", nargs="+", type=int, default=[1, 64, 256])
    parser.add_argument("--steps", type=int, default=200, help="4 kHz env steps per timing")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--settings", default="all", help="'all' or SETTINGS indices: 0,1")
    parser.add_argument("--settings-100hz", default="0,1",
                        help="indices of the budgets also timed on the 100 Hz env")  # fmt: skip
    parser.add_argument("--agreement-steps", type=int, default=4000, help="0 skips agreement")
    parser.add_argument("--settle-time", type=float, default=0.5, help="s of PD before timing")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()

    chosen = range(len(SETTINGS)) if args.settings == "all" else map(int, args.settings.split(","))
    chosen = list(chosen)
    chosen_100hz = set(map(int, args.settings_100hz.split(",")))
    info = device_info()
    print(json.dumps(info))
    rows, agree, settled = [], {}, {}
    for index in chosen:
        setting = SETTINGS[index]
        if args.agreement_steps:
            agree[index] = agreement(setting, args.agreement_steps)
        for name in args.env:
            if name != "leg" and index not in chosen_100hz:
                continue
            # the 100 Hz env does 40 inner steps per env step: keep the physics work comparable
            steps = args.steps if name == "leg" else max(2, args.steps // 40)
            for batch in args.batch:
                if (name, batch) not in settled:
                    settled[name, batch] = settled_states(name, batch, args.settle_time)
                row = time_env(name, setting, settled[name, batch], steps, args.repeats)
                row.update(agree.get(index, {}))
                rows.append(row)
                print(_format(row), flush=True)
                if args.json:  # after every row: a run cut short keeps what it measured
                    args.json.parent.mkdir(parents=True, exist_ok=True)
                    args.json.write_text(json.dumps({"device": info, "rows": rows}, indent=2))


def _format(row: dict) -> str:
    agree = (f" | max|Δqpos| {row['max_abs_qpos']:.1e} max|Δqvel| {row['max_abs_qvel']:.1e}"
             if "max_abs_qpos" in row else "")  # fmt: skip
    return (
        f"{row['env']:>10} it {row['iterations']:>3} ls {row['ls_iterations']:>2} "
        f"tol {row['tolerance']:.0e} B {row['batch']:>5}: {row['latency_ms']:8.3f} ms/step "
        f"{row['env_steps_per_s']:12.0f} env steps/s {row['physics_steps_per_s']:12.0f} "
        f"physics steps/s (compile {row['compile_s']:.0f} s){agree}"
    )


if __name__ == "__main__":
    main()
