"""Learning-curve figures from the metric rows a run writes (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_learning_curve(rows: Sequence[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Payoff, exploration σ and step scale against env steps; saved as a PNG at `path`."""
    steps = [row["env_steps"] for row in rows]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    axes[0].plot(steps, [row["normalized_payoff"] for row in rows])
    axes[0].set_ylabel("normalised discounted payoff")
    stds = [row["exploration_std"] for row in rows]
    for j in range(len(stds[0])):
        axes[1].semilogy(steps, [s[j] for s in stds], label=f"σ[{j}]")
    axes[1].set_ylabel("exploration σ")
    axes[1].legend()
    axes[2].semilogy(steps, [max(row["step_scale"], 1e-12) for row in rows])
    axes[2].set_ylabel("step scale c·α_max")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
