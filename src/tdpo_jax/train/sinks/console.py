"""The progress line on stdout: one per chunk, at most one per `min_interval_s`."""

from __future__ import annotations

import time
from collections.abc import Callable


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
