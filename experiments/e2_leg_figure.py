"""E2's figure and table from a comparison directory, including runs known only from their log.

    python experiments/e2_leg_figure.py experiments/results/compare/e2_leg_h100 \\
        --log experiments/results/compare/e2_leg_h100/e2_baselines_call2.log

Reads every `<method>_seed<k>.json` that `python -m tdpo_jax.compare` wrote under DIR, and, for
the (method, seed) pairs with no JSON, the curves that compare printed (`--log`: a device call
whose files did not come back). Writes DIR/e2_summary.json and DIR/e2_comparison.png (payoff
against env steps, 95 % bootstrap bands; against wall time only for runs with a JSON, since a log
has no clock) and prints the table: start, final and best payoff per method, and TDPO's payoff at
the baselines' budget where TDPO ran longer.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np

from tdpo_jax.baselines.plot import bootstrap_band, plot_comparison

# compare's progress lines: vmapped methods print all seeds at once (rejax's PPO as "ppo"),
# one-after-the-other methods (Brax PPO, sb3 TRPO) one seed per line
_VMAPPED = re.compile(r"^(\w+) seeds \[([\d, ]+)\]: ([\d.e+]+) steps, payoff \[([^\]]+)\]")
_ONE_SEED = re.compile(r"^(\w+) seed (\d+): ([\d.e+]+) steps, payoff (\S+)")
_VMAPPED_NAMES = {"ppo": "rejax_ppo", "td3": "td3", "tdpo": "tdpo"}


def log_records(path: Path) -> list[dict]:
    """Curves printed by compare, one record per (method, seed), with no wall time."""
    curves: dict[tuple[str, int], list[tuple[float, float]]] = {}
    for line in path.read_text().splitlines():
        if match := _VMAPPED.match(line):
            name, seeds, steps, payoffs = match.groups()
            method = _VMAPPED_NAMES.get(name, name)
            values = [float(v) for v in payoffs.split()]
            for seed, value in zip((int(s) for s in seeds.split(",")), values, strict=True):
                curves.setdefault((method, seed), []).append((float(steps), value))
        elif match := _ONE_SEED.match(line):
            method, seed, steps, payoff = match.groups()
            curves.setdefault((method, int(seed)), []).append((float(steps), float(payoff)))
    return [
        {
            "method": method,
            "seed": seed,
            "curve_env_steps": [s for s, _ in points],
            "curve_payoff": [p for _, p in points],
            "curve_wall_s": [float("nan")] * len(points),
            "final_payoff": points[-1][1],
            "source": str(path),
        }
        for (method, seed), points in sorted(curves.items())
    ]


def nearest_point(record: dict, steps: float) -> tuple[float, float]:
    """(env steps, payoff) of the record's evaluation nearest to `steps` env steps."""
    i = int(np.argmin(np.abs(np.asarray(record["curve_env_steps"], np.float64) - steps)))
    return record["curve_env_steps"][i], record["curve_payoff"][i]


def summary(records: list[dict]) -> dict[str, dict]:
    """Per method: seeds, budget, start/final/best payoffs (mean, std, bootstrap CI of the mean)."""
    out = {}
    for method in sorted({r["method"] for r in records}):
        runs = [r for r in records if r["method"] == method]
        finals = np.array([r["final_payoff"] for r in runs], np.float64)
        _, low, high = bootstrap_band(finals[:, None])
        out[method] = {
            "seeds": sorted(r["seed"] for r in runs),
            "env_steps": max(r["curve_env_steps"][-1] for r in runs),
            "first_evaluated_steps": min(r["curve_env_steps"][0] for r in runs),
            "start_mean": float(np.mean([r["curve_payoff"][0] for r in runs])),
            "final_mean": float(finals.mean()),
            "final_std": float(finals.std(ddof=1)) if len(finals) > 1 else 0.0,
            "final_ci95": [float(low[0]), float(high[0])],
            "final_best": float(finals.max()),
            "from_log_only": sorted(r["seed"] for r in runs if "source" in r),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("directory", type=Path)
    parser.add_argument("--log", type=Path, nargs="*", default=[])
    args = parser.parse_args()
    records = [json.loads(p.read_text()) for p in sorted(args.directory.glob("*_seed*.json"))]
    have = {(r["method"], r["seed"]) for r in records}
    for log in args.log:
        extra = [r for r in log_records(log) if (r["method"], r["seed"]) not in have]
        records += extra
        have |= {(r["method"], r["seed"]) for r in extra}
    table = summary(records)
    baseline_budget = min(
        (row["env_steps"] for method, row in table.items() if method != "tdpo"), default=None
    )
    if "tdpo" in table and baseline_budget and table["tdpo"]["env_steps"] > baseline_budget:
        at = [nearest_point(r, baseline_budget) for r in records if r["method"] == "tdpo"]
        payoffs = [p for _, p in at]
        table["tdpo"]["at_baseline_budget"] = {
            "env_steps": max(s for s, _ in at), "mean": float(np.mean(payoffs)),
            "std": float(np.std(payoffs, ddof=1)),
        }  # fmt: skip
    (args.directory / "e2_summary.json").write_text(json.dumps(table, indent=1))
    plot_comparison(records, args.directory / "e2_comparison.png", "E2, leg (T = 8000)")
    print(f"{'method':<10} {'seeds':>5} {'env steps':>10} {'first eval':>18} {'final':>16} "
          f"{'95% CI':>18} {'best':>8}")  # fmt: skip
    for method, row in table.items():
        final = f"{row['final_mean']:.2f} ± {row['final_std']:.2f}"
        ci = f"[{row['final_ci95'][0]:.2f}, {row['final_ci95'][1]:.2f}]"
        print(f"{method:<10} {len(row['seeds']):>5} {row['env_steps']:>10.3g} "
              f"{row['start_mean']:>8.2f} @ {row['first_evaluated_steps']:<7.2g} {final:>16} "
              f"{ci:>18} {row['final_best']:>8.2f}")  # fmt: skip
        if "at_baseline_budget" in row:
            at = row["at_baseline_budget"]
            print(
                f"{'':<10} at {at['env_steps']:.4g} steps (nearest evaluation to the "
                f"baselines' budget): {at['mean']:.2f} ± {at['std']:.2f}"
            )


if __name__ == "__main__":
    main()
