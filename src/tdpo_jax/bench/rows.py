"""The bench's raw-throughput row, one shape for every implementation that fills it (the scan, the
rollout kernel, MuJoCo Warp in `warp_peer`)."""

from __future__ import annotations


def raw_row(
    env_name: str, lanes: int, steps: int, settle_steps: int, compile_s: float, run_s: float
) -> dict:
    """One raw-throughput row: `steps` timed batched steps of `lanes` lanes took `run_s`."""
    return {
        "env": env_name,
        "lanes": lanes,
        "steps": steps,
        "settle_steps": settle_steps,
        "compile_s": compile_s,
        "env_steps_per_s": lanes * steps / run_s,
        "step_latency_us": 1e6 * run_s / steps,
    }
