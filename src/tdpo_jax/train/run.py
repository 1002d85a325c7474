"""A training run on disk: config, metrics, checkpoints, logs, policy, summary and plot; resumable.

Layout of a run directory:
    config.json           env name and options, TDPOConfig, HParams, seed, budget, device, x64
    metrics.jsonl         one JSON row per iteration, appended after every chunk
    checkpoint/<it>/      the whole TrainState + that config + the metrics offset (orbax), the
                          last `keep_checkpoints`, saved every `checkpoint_every_s` (or every
                          `checkpoint_every` iterations), on SIGINT/SIGTERM and at the end
    tensorboard/          TensorBoard event files (`--log tensorboard`, the default)
    wandb/                Weights & Biases files (`--log wandb`)
    policy.npz            final policy (`load_policy`, `python -m tdpo_jax.evaluate`)
    policy_interrupted.npz  the policy reached when a run stopped early (signal or error)
    summary.json          first/final/best payoff, steps, training time
    learning_curve.png    payoff, σ and step scale against env steps
`run_training` starts a run in a new (or `overwrite`n) directory; `resume_training` continues one
from its latest checkpoint and ends bit-identical to the uninterrupted run.
"""

from __future__ import annotations

import dataclasses
import json
import secrets
from pathlib import Path
from typing import Any

import jax
from brax.envs.base import Env

from tdpo_jax import envs, sharding
from tdpo_jax.config import HParams, TDPOConfig, for_env, validate
from tdpo_jax.files import write_atomic
from tdpo_jax.iteration import TrainState
from tdpo_jax.policy import check_finite, save_policy
from tdpo_jax.rundir.checkpoint import RunCheckpoints
from tdpo_jax.rundir.directory import (
    default_run_dir,
    prepare_new_run_dir,
    read_rows,
    read_run_config,
    truncate_metrics,
)
from tdpo_jax.rundir.resume import config_changes, latest_checkpoint
from tdpo_jax.rundir.signals import StopOnSignals
from tdpo_jax.train import ChunkSizer, TrainingInterrupted, fit, iterations_for_budget
from tdpo_jax.train.plots import plot_learning_curve
from tdpo_jax.train.sinks import PrintProgress, TensorBoardSink, WandbSink, fan_out


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How a run is cut into chunks, logged and checkpointed (none of it changes the numbers)."""

    chunk_size: int | None = None  # iterations per jitted chunk; None: sized by wall time
    chunk_seconds: float = 20.0  # wall seconds per chunk when sized by wall time
    log: tuple[str, ...] = ("tensorboard",)  # extra sinks: tensorboard, wandb
    checkpoint: bool = True  # periodic checkpoints (needed to resume)
    checkpoint_every_s: float | None = 600.0  # save when this much wall time passed
    checkpoint_every: int | None = None  # and/or every this many iterations
    keep_checkpoints: int = 3  # the last K are kept
    max_consecutive_rejections: int = 10  # stop after this many non-finite updates in a row
    heartbeat_s: float = 30.0  # "still running" lines during a long chunk or compile
    print_every_s: float = 5.0  # at most one progress line per this many seconds

    def validate(self) -> None:
        """Raises ValueError naming a bad option (before anything is created)."""
        ChunkSizer(self.chunk_size, self.chunk_seconds)
        checks = {
            "keep_checkpoints": (self.keep_checkpoints, self.keep_checkpoints >= 1, "≥ 1"),
            "checkpoint_every_s": (
                self.checkpoint_every_s,
                self.checkpoint_every_s is None or self.checkpoint_every_s > 0,
                "> 0",
            ),
            "checkpoint_every": (
                self.checkpoint_every,
                self.checkpoint_every is None or self.checkpoint_every >= 1,
                "≥ 1",
            ),
            "max_consecutive_rejections": (
                self.max_consecutive_rejections,
                self.max_consecutive_rejections >= 1,
                "≥ 1",
            ),
        }
        for name, (value, ok, valid) in checks.items():
            if not ok:
                raise ValueError(f"invalid {name}={value!r}; valid: {valid}")
        unknown = sorted(set(self.log) - {"tensorboard", "wandb"})
        if unknown:
            raise ValueError(f"unknown log target(s) {unknown}; valid: tensorboard, wandb")


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """First, final and best normalised payoff, step counts and throughput of a run's rows."""
    payoffs = [row["normalized_payoff"] for row in rows]
    last = rows[-1]
    seconds = sum(row.get("wall_time_s", 0.0) for row in rows)
    return {
        "iterations": last["iteration"],
        "env_steps": last["env_steps"],
        "counted_steps": last["counted_steps"],
        "initial_normalized_payoff": payoffs[0],
        "final_normalized_payoff": payoffs[-1],
        "best_normalized_payoff": max(payoffs),
        "final_undiscounted_return": last["undiscounted_return"],
        "final_exploration_std": last["exploration_std"],
        "rejected_iterations": sum(bool(row.get("rejected")) for row in rows),
        "wall_time_s": seconds,  # the iterations' own time, compiles excluded
        "env_steps_per_s": last["env_steps"] / seconds if seconds > 0 else None,
    }


def run_training(
    env: Env,
    config: TDPOConfig,
    hparams: HParams,
    *,
    seed: int,
    env_name: str,
    num_iterations: int | None = None,
    num_timesteps: int | None = None,
    run_dir: str | Path | None = None,
    env_options: dict[str, Any] | None = None,
    options: RunOptions = RunOptions(),
    overwrite: bool = False,
) -> tuple[TrainState, dict[str, Any]]:
    """Trains a new run into `run_dir` (default: a new runs/<env>-seed<seed>-<time>-<random>).

    Raises:
      ValueError: a bad setting or budget; FileExistsError: `run_dir` holds files (pass
        `overwrite=True` to replace a previous run). Both before anything is written.
    """
    validate(config, hparams)
    options.validate()
    # lane_devices beyond the local devices is refused here, before the run dir exists
    devices = sharding.describe_devices(sharding.lane_mesh(config.lane_devices).devices.flat)
    target = _target_iterations(env, config, num_iterations, num_timesteps, default=None)
    run_dir = (
        default_run_dir(env_name, seed)
        if run_dir is None
        else prepare_new_run_dir(run_dir, overwrite)
    )
    record = {
        "env": env_name,
        "env_options": env_options or {},
        "seed": seed,
        "config": dataclasses.asdict(config),
        "hparams": {k: float(v) for k, v in hparams._asdict().items()},
        "num_iterations": target,
        "device": devices,
        "x64": bool(jax.config.jax_enable_x64),
        "run_id": secrets.token_hex(8),
        "run_options": dataclasses.asdict(options),  # a resumed run keeps them
    }
    write_atomic(run_dir / "config.json", json.dumps(record, indent=2))
    return _train_into(Path(run_dir), env, config, hparams, record, None, target, options)


def resume_training(
    run_dir: str | Path,
    *,
    num_iterations: int | None = None,
    num_timesteps: int | None = None,
    options: RunOptions | dict[str, Any] | None = None,
    changes: dict[str, Any] | None = None,
    allow_config_change: bool = False,
) -> tuple[TrainState, dict[str, Any]]:
    """Continues the run in `run_dir` from its latest readable checkpoint, to its own budget (or
    to `num_iterations` / `num_timesteps` in total); metrics.jsonl is cut back to that checkpoint.

    Args:
      options: RunOptions to use, or a dict of the ones to change; None: the run's own.
      changes: settings that differ from the saved ones ("env", "seed", "env_options" or TDPO
        field names); refused unless `allow_config_change`.
    Raises:
      FileNotFoundError / ValueError: no run there, a config change, x64 mismatch, a budget
        smaller than what is done.
    """
    run_dir = Path(run_dir)
    record = read_run_config(run_dir)
    if not isinstance(options, RunOptions):
        saved = {**record.get("run_options", {}), **(options or {})}
        saved["log"] = tuple(saved.get("log", RunOptions.log))
        options = RunOptions(**saved)
    options.validate()
    record["run_options"] = dataclasses.asdict(options)
    if bool(record.get("x64", False)) != bool(jax.config.jax_enable_x64):
        want = "with" if record.get("x64") else "without"
        raise ValueError(f"--resume {run_dir}: that run computed {want} --x64; resume it so")
    changed = config_changes(record, changes or {})
    if changed and not allow_config_change:
        raise ValueError(
            f"--resume {run_dir}: {'; '.join(changed)}. A resumed run keeps its settings; pass "
            "--allow-config-change to continue with the new ones"
        )
    record = {**record, **_apply_changes(record, changes or {})}
    record.setdefault("run_id", secrets.token_hex(8))  # a run from before run ids
    env = envs.make(record["env"], **record["env_options"])
    config, hparams = for_env(env, **record["config"], **record["hparams"])
    saved_target = record.get("num_iterations")
    target = _target_iterations(env, config, num_iterations, num_timesteps, saved_target)
    record["num_iterations"] = target
    checkpoint_dir = run_dir / "checkpoint"
    checkpoints = RunCheckpoints(checkpoint_dir) if checkpoint_dir.is_dir() else None
    state, progress = latest_checkpoint(checkpoints, env, config, hparams, record["seed"], print)
    if checkpoints is not None:
        checkpoints.close()
    done = int(state.iteration) if state is not None else 0
    if target < done:
        raise ValueError(f"--iterations {target} is fewer than the {done} already done")
    truncate_metrics(run_dir / "metrics.jsonl", progress.get("metrics_bytes"), done)
    write_atomic(run_dir / "config.json", json.dumps(record, indent=2))
    print(f"resuming {run_dir} at iteration {done} of {target}")
    purge = progress.get("env_steps", 0)
    return _train_into(run_dir, env, config, hparams, record, state, target, options, purge)


def _apply_changes(record: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """The record's fields with `changes` applied (TDPO names go into config / hparams)."""
    out = {k: record[k] for k in ("env", "seed", "env_options", "config", "hparams")}
    out["config"], out["hparams"] = dict(out["config"]), dict(out["hparams"])
    for name, value in changes.items():
        if name in ("env", "seed", "env_options"):
            out[name] = value
        elif name in out["config"]:
            out["config"][name] = value
        else:
            out["hparams"][name] = value
    return out


def _target_iterations(env, config, iterations, timesteps, default) -> int:
    if iterations is not None and timesteps is not None:
        raise ValueError("give --iterations or --num-timesteps, not both")
    if timesteps is not None:
        if timesteps < 1:
            raise ValueError(f"--num-timesteps {timesteps} must be ≥ 1")
        return iterations_for_budget(env, config, timesteps)
    target = iterations if iterations is not None else default
    if target is None:
        raise ValueError("no budget: pass --iterations N or --num-timesteps N")
    if target < 1:
        raise ValueError(f"--iterations {target} must be ≥ 1")
    return target


def _train_into(run_dir, env, config, hparams, record, state, target, options, purge=None):
    """Trains from `state` (None: fresh) to `target` iterations, writing into `run_dir`."""
    done = int(state.iteration) if state is not None else 0
    sinks = _make_sinks(options.log, run_dir, record, purge)
    checkpoints = (
        RunCheckpoints(
            run_dir / "checkpoint",
            record,
            options.keep_checkpoints,
            options.checkpoint_every_s,
            options.checkpoint_every,
        )
        if options.checkpoint
        else None
    )
    try:
        if target > done:
            state = _fit_with_signals(
                run_dir, env, config, hparams, record, state, target - done, options, sinks,
                checkpoints,
            )  # fmt: skip
    finally:
        for sink in sinks:
            sink.close()
        if checkpoints is not None:
            checkpoints.close()
    return state, _write_outputs(run_dir, state, record["env"])


def _fit_with_signals(run_dir, env, config, hparams, record, state, n, options, sinks, ckpts):
    with StopOnSignals() as stop:
        try:
            state, _ = fit(
                env, config, hparams, jax.random.PRNGKey(record["seed"]), n, options.chunk_size,
                run_dir / "metrics.jsonl", print, state,
                progress_fn=fan_out([PrintProgress(min_interval_s=options.print_every_s), *sinks]),
                checkpoints=ckpts,
                should_stop=stop.reason, chunk_seconds=options.chunk_seconds,
                max_consecutive_rejections=options.max_consecutive_rejections,
                heartbeat_s=options.heartbeat_s,
            )  # fmt: skip
        except BaseException as exc:
            _save_interrupted(run_dir, exc)
            raise
    return state


def _save_interrupted(run_dir: Path, exc: BaseException) -> None:
    reached = getattr(exc, "train_state", None)
    if reached is None or int(reached.iteration) == 0:
        if isinstance(exc, TrainingInterrupted):
            print("stopped before the first iteration completed: nothing to save")
        return
    try:
        check_finite(reached.params)
        save_policy(run_dir / "policy_interrupted.npz", reached.params)
    except (ValueError, OSError) as error:
        print(f"the policy reached was not saved: {error}")
        return
    print(
        f"stopped at iteration {int(reached.iteration)}; policy so far saved to "
        f"{run_dir / 'policy_interrupted.npz'}"
    )
    if isinstance(exc, TrainingInterrupted):
        print(f"continue with: python -m tdpo_jax.train --resume {run_dir}")


def _make_sinks(targets, run_dir: Path, record: dict[str, Any], purge: int | None) -> list:
    sinks: list = []
    if "tensorboard" in targets:
        sinks.append(TensorBoardSink(run_dir / "tensorboard", purge_step=purge))
    if "wandb" in targets:
        (run_dir / "wandb").mkdir(exist_ok=True)
        sinks.append(WandbSink(run_dir / "wandb", record, record["run_id"]))
    return sinks


def _write_outputs(run_dir: Path, state: TrainState, env_name: str) -> dict[str, Any]:
    rows = read_rows(run_dir / "metrics.jsonl")
    summary = summarize(rows)
    save_policy(run_dir / "policy.npz", state.params)
    write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
    plot_learning_curve(rows, run_dir / "learning_curve.png", title=env_name)
    print(
        f"done: {summary['iterations']} iterations, {summary['env_steps']:.4g} env steps in "
        f"{summary['wall_time_s']:.1f} s; payoff {summary['initial_normalized_payoff']:+.5g} → "
        f"{summary['final_normalized_payoff']:+.5g} (best {summary['best_normalized_payoff']:+.5g})"
        f"; outputs in {run_dir}"
    )
    return summary
