"""Training metrics as data: grouped names, and the sinks that consume them.

`fit(..., progress_fn=fn)` calls `fn(env_steps, metrics)` once per iteration, in order, after
each chunk (Brax's `progress_fn(step, metrics)` convention), with `metrics` a flat dict of floats
under grouped names:

    train/…        payoff, return, advantages, gradient norm, step counts, rejections
    cg/…           CG iterations, residuals, convergence
    line_search/…  α_max, the chosen coefficient, the step scale, W₂, predicted and realised gain
    explore/…      the exploration σ per action dimension (explore/std_0, explore/std_1, …)
    time/…         seconds per iteration, since the start, iterations/s, env steps/s, and
                   time/chunk_end (1 on the last iteration of a chunk, else 0)

The rows that `fit` returns and writes to metrics.jsonl keep the flat names (`normalized_payoff`,
`env_steps`, …); `grouped` and `flat` map one to the other. Sinks: `PrintProgress` (stdout),
`JsonlSink` (metrics.jsonl), `TensorBoardSink` (tensorboardX) and `WandbSink` (imported only when
made). Each is `sink(env_steps, metrics)` plus `close()`.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Protocol

ProgressFn = Callable[[int, dict[str, float]], None]

# Flat row name → grouped name. A row key not listed here is grouped as train/<key>.
GROUPED_NAMES = {
    "iteration": "train/iteration",
    "normalized_payoff": "train/normalized_payoff",
    "undiscounted_return": "train/undiscounted_return",
    "advantage_mean": "train/advantage_mean",
    "advantage_std": "train/advantage_std",
    "gradient_norm": "train/gradient_norm",
    "env_steps": "train/env_steps",
    "counted_steps": "train/counted_steps",
    "cg_iterations": "cg/iterations",
    "cg_residual_sq_init": "cg/residual_sq_init",
    "cg_residual_sq_final": "cg/residual_sq_final",
    "cg_converged": "cg/converged",
    "max_step_scale": "line_search/max_step_scale",
    "line_search_coef": "line_search/coef",
    "step_scale": "line_search/step_scale",
    "w2": "line_search/w2",
    "predicted_gain": "line_search/predicted_gain",
    "line_search_gain": "line_search/gain",
    "exploration_std": "explore/std",
    "wall_time_s": "time/iteration_s",
    "elapsed_s": "time/elapsed_s",
}
_FLAT_NAMES = {group: flat for flat, group in GROUPED_NAMES.items()}
# Row keys that are not floats (their type is restored by `flat`).
INT_KEYS = ("iteration", "env_steps", "counted_steps", "cg_iterations", "consecutive_rejections",
            "nonfinite_mask")  # fmt: skip
BOOL_KEYS = ("cg_converged", "rejected")
# Grouped values derived from the row, not stored in it.
DERIVED = ("time/iterations_per_s", "time/env_steps_per_s", "time/chunk_end")


def grouped(row: dict[str, Any], steps_per_iteration: int = 0, chunk_end: bool = True) -> dict:
    """The grouped metrics of one flat row (vectors become name_0, name_1, …; bools 0/1)."""
    metrics: dict[str, float] = {}
    for key, value in row.items():
        name = GROUPED_NAMES.get(key, f"train/{key}")
        if isinstance(value, list | tuple):
            metrics.update({f"{name}_{j}": float(v) for j, v in enumerate(value)})
        else:
            metrics[name] = float(value)
    seconds = row.get("wall_time_s")
    if seconds:
        metrics["time/iterations_per_s"] = 1.0 / seconds
        metrics["time/env_steps_per_s"] = steps_per_iteration / seconds
    metrics["time/chunk_end"] = float(chunk_end)
    return metrics


def flat(metrics: dict[str, float]) -> dict[str, Any]:
    """The flat row of grouped metrics (the inverse of `grouped`, derived values dropped)."""
    row: dict[str, Any] = {}
    for name, value in metrics.items():
        if name in DERIVED:
            continue
        base, _, index = name.rpartition("_")
        if (
            name not in _FLAT_NAMES
            and index.isdigit()
            and (base in _FLAT_NAMES or base.startswith("train/"))
        ):  # a vector's element, in order: name_0, name_1, …
            row.setdefault(_FLAT_NAMES.get(base, base.removeprefix("train/")), []).append(value)
            continue
        key = _FLAT_NAMES.get(name, name.removeprefix("train/"))
        row[key] = int(value) if key in INT_KEYS else bool(value) if key in BOOL_KEYS else value
    return row


class Sink(Protocol):
    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None: ...

    def close(self) -> None: ...


def fan_out(sinks: Sequence[ProgressFn]) -> ProgressFn:
    """One progress_fn that calls every sink in turn."""

    def progress_fn(env_steps: int, metrics: dict[str, float]) -> None:
        for sink in sinks:
            sink(env_steps, metrics)

    return progress_fn


class PrintProgress:
    """One line per chunk (its last iteration) through `log` (default print), at most one per
    `min_interval_s` seconds (the first always): short chunks at the end of a run would
    otherwise print a line each."""

    def __init__(self, log: Callable[[str], None] = print, min_interval_s: float = 0.0) -> None:
        self.log, self.min_interval_s = log, min_interval_s
        self.last: float | None = None

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        if not metrics.get("time/chunk_end", 1.0):
            return
        now = time.monotonic()
        if self.last is None or now - self.last >= self.min_interval_s:
            self.log(progress_line(env_steps, metrics))
            self.last = now

    def close(self) -> None:
        pass


def progress_line(env_steps: int, m: dict[str, float]) -> str:
    """The human-readable line of one iteration's grouped metrics."""
    std = ",".join(f"{v:.3g}" for k, v in sorted(m.items()) if k.startswith("explore/std_"))
    line = (
        f"it {int(m['train/iteration']):6d} | env_steps {env_steps:.4g} | "
        f"payoff {m['train/normalized_payoff']:+.5g} | "
        f"return {m['train/undiscounted_return']:+.5g} | σ [{std}] | "
        f"cg r² {m['cg/residual_sq_final']:.2e} | ls c {m['line_search/coef']:.3g} | "
        f"step {m['line_search/step_scale']:.3g}"
    )
    if "time/iterations_per_s" in m:
        line += (
            f" | {m['time/iterations_per_s']:.3g} it/s | {m['time/env_steps_per_s']:.3g} steps/s"
        )
    if m.get("train/rejected"):
        line += f" | REJECTED non-finite ({int(m['train/consecutive_rejections'])} in a row)"
    return line


class JsonlSink:
    """Appends each iteration's flat row to a JSONL file; one write per chunk.

    A failed write (a full disk) truncates the file back to its last complete row before the
    error propagates, so the file never ends in half a line. `offset` is the file's size after
    the last complete write (saved with each checkpoint).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.pending: list[str] = []
        self.offset = self.path.stat().st_size if self.path.exists() else 0

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        self.pending.append(json.dumps(flat(metrics)) + "\n")
        if metrics.get("time/chunk_end", 1.0):
            self.flush()

    def flush(self) -> None:
        if not self.pending:
            return
        data = "".join(self.pending)
        try:
            with open(self.path, "a") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        except OSError as error:
            with open(self.path, "r+") as f:
                f.truncate(self.offset)
            raise OSError(f"cannot append to {self.path}: {error.strerror or error}") from error
        self.offset += len(data.encode())
        self.pending = []

    def close(self) -> None:
        self.flush()


class TensorBoardSink:
    """Scalars against env steps in a TensorBoard event file (tensorboardX).

    `purge_step` (a resumed run's checkpointed env steps) tells TensorBoard to drop the events
    that an interrupted run wrote past its checkpoint.
    """

    def __init__(self, logdir: str | Path, purge_step: int | None = None) -> None:
        from tensorboardX import SummaryWriter

        self.writer = SummaryWriter(str(logdir), purge_step=purge_step, flush_secs=30)

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        for name, value in metrics.items():
            if name != "time/chunk_end" and math.isfinite(value):
                self.writer.add_scalar(name, value, global_step=env_steps)
        if metrics.get("time/chunk_end", 1.0):
            self.writer.flush()

    def close(self) -> None:
        self.writer.close()


class WandbSink:
    """Weights & Biases logging (`pip install wandb`; imported only when this sink is made)."""

    def __init__(self, run_dir: str | Path, config: dict[str, Any], run_id: str) -> None:
        try:
            import wandb
        except ImportError:
            raise ValueError("--log wandb needs the wandb package: pip install wandb") from None
        self.run = wandb.init(
            project=os.environ.get("WANDB_PROJECT", "tdpo_jax"),
            dir=str(run_dir),
            config=config,
            id=run_id,
            resume="allow",
        )

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        self.run.log({k: v for k, v in metrics.items() if k != "time/chunk_end"}, step=env_steps)

    def close(self) -> None:
        self.run.finish()


LOG_TARGETS = ("tensorboard", "wandb")


def parse_log_targets(spec: str | Iterable[str]) -> tuple[str, ...]:
    """'tensorboard,wandb' (or a sequence of names; 'none' or '' for neither) → checked names.

    Raises:
      ValueError: an unknown target (the message lists the valid ones).
    """
    names = spec.split(",") if isinstance(spec, str) else list(spec)
    names = [n.strip() for n in names if n.strip() and n.strip() != "none"]
    unknown = sorted(set(names) - set(LOG_TARGETS))
    if unknown:
        raise ValueError(
            f"--log {','.join(names)!r}: unknown target(s) {unknown}; valid: "
            f"{', '.join(LOG_TARGETS)} (stdout and metrics.jsonl are always written), or none"
        )
    return tuple(dict.fromkeys(names))
