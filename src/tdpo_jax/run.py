"""A training run on disk: config, metrics JSONL, final policy, checkpoint, summary and plot.

Layout of a run directory:
    config.json         env name and options, TDPOConfig, HParams, seed, device
    metrics.jsonl       one JSON row per iteration, appended after every chunk
    policy.npz          final policy (`tdpo_jax.policy.load_policy`, `python -m tdpo_jax.evaluate`)
    checkpoint/         the whole final TrainState (orbax)
    summary.json        first/final/best payoff, steps, wall time
    learning_curve.png  payoff, σ and step scale against env steps
If training stops on an error or Ctrl-C, the rows so far stay, and the policy reached is saved as
policy_interrupted.npz before the error propagates.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import jax
from brax.envs.base import Env

from tdpo_jax.checkpoint import save_train_state
from tdpo_jax.config import HParams, TDPOConfig
from tdpo_jax.iteration import TrainState
from tdpo_jax.plots import plot_learning_curve
from tdpo_jax.policy import save_policy
from tdpo_jax.train import fit


def summarize(rows: list[dict[str, Any]], wall_time_s: float) -> dict[str, Any]:
    """First, final and best normalised payoff, step counts and throughput of a run."""
    payoffs = [row["normalized_payoff"] for row in rows]
    last = rows[-1]
    return {
        "iterations": last["iteration"],
        "env_steps": last["env_steps"],
        "counted_steps": last["counted_steps"],
        "initial_normalized_payoff": payoffs[0],
        "final_normalized_payoff": payoffs[-1],
        "best_normalized_payoff": max(payoffs),
        "final_undiscounted_return": last["undiscounted_return"],
        "final_exploration_std": last["exploration_std"],
        "wall_time_s": wall_time_s,
        "env_steps_per_s": last["env_steps"] / wall_time_s if wall_time_s > 0 else None,
    }


def run_training(
    env: Env,
    config: TDPOConfig,
    hparams: HParams,
    *,
    seed: int,
    num_iterations: int,
    chunk_size: int,
    run_dir: Path,
    env_name: str,
    env_options: dict[str, Any] | None = None,
    save_checkpoint: bool = True,
) -> tuple[TrainState, dict[str, Any]]:
    """Runs `fit` and writes the run directory; returns (final state, summary)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics_path = run_dir / "metrics.jsonl"
    metrics_path.unlink(missing_ok=True)
    device = jax.devices()[0]
    (run_dir / "config.json").write_text(
        json.dumps(
            {
                "env": env_name,
                "env_options": env_options or {},
                "seed": seed,
                "config": dataclasses.asdict(config),
                "hparams": hparams._asdict(),
                "device": f"{device.platform}:{device.device_kind}",
                "x64": jax.config.jax_enable_x64,
            },
            indent=2,
        )
    )
    start = time.perf_counter()
    try:
        state, rows = fit(
            env,
            config,
            hparams,
            jax.random.PRNGKey(seed),
            num_iterations,
            chunk_size,
            metrics_path=metrics_path,
        )
    except BaseException as exc:
        reached = getattr(exc, "train_state", None)
        if reached is not None:
            save_policy(run_dir / "policy_interrupted.npz", reached.params)
            print(f"stopped early; policy so far saved to {run_dir / 'policy_interrupted.npz'}")
        raise
    summary = summarize(rows, time.perf_counter() - start)
    save_policy(run_dir / "policy.npz", state.params)
    if save_checkpoint:
        save_train_state(run_dir / "checkpoint", state)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_learning_curve(rows, run_dir / "learning_curve.png", title=env_name)
    print(
        f"done: {summary['iterations']} iterations, {summary['env_steps']:.4g} env steps in "
        f"{summary['wall_time_s']:.1f} s; payoff {summary['initial_normalized_payoff']:+.5g} → "
        f"{summary['final_normalized_payoff']:+.5g} (best {summary['best_normalized_payoff']:+.5g})"
        f"; outputs in {run_dir}"
    )
    return state, summary
