"""Markdown table of `python -m tdpo_jax.compare` results: one row per (run directory, method).

Final payoff: mean ± std over seeds and the 95% bootstrap interval of the mean (1000 resamples);
the wall time and, as E8 (the paper's Fig. 10) counts it, the wall seconds per 10⁶ state-action
pairs (training and the scoring between chunks together; the device named); also re-draws each
directory's `comparison.png` from whatever JSON is there (so a stage cut short still gets its
figure).

    python experiments/compare_table.py experiments/results/compare/* > table.md
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from tdpo_jax.baselines.plot import bootstrap_band, plot_comparison


def rows_of(directory: Path) -> list[str]:
    records = [json.loads(p.read_text()) for p in sorted(directory.glob("*_seed*.json"))]
    if not records:
        return []
    plot_comparison(records, directory / "comparison.png", records[0]["env"])
    rows = []
    for method in dict.fromkeys(r["method"] for r in records):
        runs = [r for r in records if r["method"] == method]
        final = np.array([r["final_payoff"] for r in runs])
        _, low, high = bootstrap_band(final[:, None])
        walls = [r["wall_time_s"] for r in runs]  # vmapped seeds share one clock
        wall = max(walls) if runs[0]["seeds_in_batch"] > 1 else sum(walls)
        # E8's unit (the paper's Fig. 10): wall seconds per 10⁶ state-action pairs, all seeds'
        # pairs on this clock (training and the scoring between chunks together)
        pairs = sum(r["env_steps"] for r in runs)
        rows.append(
            f"| `{runs[0]['env']}` | {method} | {len(runs)} | {runs[0]['env_steps']:.3g} | "
            f"{final.mean():+.3f} ± {final.std():.3f} | [{low[0]:+.3f}, {high[0]:+.3f}] | "
            f"{final.max():+.3f} | {wall:.0f} | {1e6 * wall / pairs:.3g} | "
            f"{runs[0].get('device', '?')} |"
        )
    return rows


def main(directories: list[str]) -> None:
    print("| env | method | seeds | env steps / seed | final payoff (mean ± std) | 95% CI | best "
          "seed | wall s (all seeds) | s per 10⁶ pairs | device |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for directory in directories:
        for row in rows_of(Path(directory)):
            print(row)


if __name__ == "__main__":
    main(sys.argv[1:])
