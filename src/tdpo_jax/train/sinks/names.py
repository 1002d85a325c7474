"""The grouped metric names that sinks see, and the map between them and the flat rows.

`fit` writes the flat rows (`iteration`, `normalized_payoff`, `env_steps`, …) to metrics.jsonl
as they are and hands each sink the grouped metrics of a row (`grouped`); `flat` is the inverse,
for a caller that holds grouped metrics and wants the row back.
"""

from __future__ import annotations

from typing import Any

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
