"""What a hyper-parameter search trains and how it scores: `SearchSettings`.

Its own module so that the search (`tdpo_jax.hpo`) and its reports (`tdpo_jax.hpo.report`) both
import it without importing each other.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Literal

Objective = Literal["final", "best_last_k"]

RESUME_FIELDS = (
    "env", "env_options", "iterations", "seeds", "objective", "last_k",
    "eval_episodes", "eval_seed", "eval_discount", "fixed", "space", "x64",
)  # fmt: skip
"""Settings a resumed study must share; trials, batch, sampler seed and out_dir may change."""


@dataclasses.dataclass(frozen=True)
class SearchSettings:
    """What a search trains and how it scores (RESUME_FIELDS must match on resume)."""

    env: str
    env_options: dict[str, Any]
    iterations: int
    seeds: int
    objective: Objective
    last_k: int  # scored iterations of 'best_last_k' (1 for 'final')
    eval_episodes: int
    eval_seed: int
    eval_discount: float | None  # None: the env's payoff metric (tdpo_jax.scoring)
    fixed: dict[str, Any]  # TDPO settings shared by every trial (--set)
    space: tuple[str, ...]  # dimension specs; () is `hpo.space.default_space`
    x64: bool
    trials: int = 30
    batch: int = 10
    sampler_seed: int = 0
    enqueue_defaults: bool = True
    out_dir: Path = Path("runs/hpo")
    devices: int | None = None  # local devices a batch's lanes are split over (None: all)

    def signature(self) -> dict[str, Any]:
        """The settings a resumed study must share (JSON-normalised)."""
        return json.loads(json.dumps({k: getattr(self, k) for k in RESUME_FIELDS}, default=str))

    def check(self) -> None:
        """Raises ValueError naming the first count or option out of range."""
        counts = {"trials": self.trials, "batch": self.batch, "seeds": self.seeds}
        counts.update(iterations=self.iterations, eval_episodes=self.eval_episodes)
        bad = {name: n for name, n in counts.items() if n < 1}
        if bad:
            raise ValueError(f"counts must be ≥ 1, got {bad}")
        if self.objective not in ("final", "best_last_k"):
            raise ValueError(f"objective {self.objective!r}; valid: 'final', 'best_last_k'")
        if not 1 <= self.last_k <= self.iterations:
            raise ValueError(f"last_k={self.last_k} must be in 1 … iterations={self.iterations}")
        if self.objective == "final" and self.last_k != 1:
            raise ValueError("last_k applies to objective 'best_last_k' only")
        if self.eval_discount is not None and not 0.0 < self.eval_discount < 1.0:
            raise ValueError(f"eval_discount={self.eval_discount}; valid: 0 < γ < 1")
