"""E1 analysis: does each method's best policy meet the NLR pendulum's targets? (paper Fig. 16)

Reads the `python -m tdpo_jax.compare` outputs of `pendulum_nlr*` runs, takes each method's best
seed by final payoff, rolls it out from fixed initial states (`nlr_pendulum.evaluate`) and checks
  * band: the peak AC frequency lies in the rewarded band (f_des, 1.2 f_des);
  * offset: the mean of θ − π is within ±5° of the target offset;
  * amplitude: the standard deviation of θ − π is at most the target (R_amp = 0 there) and
    above 0.02 rad (a still pendulum meets "at most" trivially, so it does not count);
then plots the best policy's signals in time and frequency with the targets marked.

    python experiments/nlr_targets.py --dirs experiments/results/compare/e1_v1 [more dirs] \\
        --json experiments/results/nlr_targets.json [--all-seeds]
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import tyro

sys.path.insert(0, str(Path(__file__).parent))
from nlr_pendulum import evaluate, plot  # noqa: E402

from tdpo_jax import envs  # noqa: E402
from tdpo_jax.evaluate import load_for_env  # noqa: E402

TARGET_KEYS = ("band_met", "offset_met", "amplitude_met")
OFFSET_TOLERANCE_RAD = math.radians(5.0)
STILL_STD_RAD = 0.02


@dataclasses.dataclass
class Args:
    dirs: tuple[Path, ...]
    """compare output directories of pendulum_nlr* envs."""
    episodes: int = 16
    """Initial states of the check (nlr_pendulum.evaluate's fixed set)."""
    json: Path = Path("experiments/results/nlr_targets.json")
    """Summary of every (dir, method) written here; figures go beside each dir's JSON."""
    all_seeds: bool = False
    """Check every seed, not only each method's best (the figure stays the best seed's), and
    count per (dir, method) the seeds that meet each target."""


def check(result: dict) -> dict:
    """Band / offset / amplitude verdicts of an `nlr_pendulum.evaluate` result (episode means)."""
    a, t = result["achieved"], result["targets"]
    low, high = t["frequency_band_hz"]
    peak, mean, std = a["peak_frequency"]["mean"], a["mean"]["mean"], a["std"]["mean"]
    return {
        "payoff": result["normalized_discounted_payoff"],
        "peak_frequency_hz": peak,
        "offset_rad": mean,
        "std_rad": std,
        "band_met": bool(low < peak < high),
        "offset_met": bool(abs(mean - t["offset_rad"]) <= OFFSET_TOLERANCE_RAD),
        "amplitude_met": bool(STILL_STD_RAD < std <= t["std_rad_at_most"]),
        "targets": t,
    }


def main(args: Args) -> list[dict]:
    rows = []
    for directory in args.dirs:
        methods = sorted({p.name.split("_seed")[0] for p in directory.glob("*_seed*.json")})
        for method in methods:
            records = [json.loads(p.read_text()) for p in directory.glob(f"{method}_seed*.json")]
            records.sort(key=lambda r: r["final_payoff"], reverse=True)  # the best seed first
            checked = []
            for rank, record in enumerate(records if args.all_seeds else records[:1]):
                # ours as saved, a baseline's with its squash/scale around the env
                params, env = load_for_env(record["policy"], envs.make(record["env"]))
                result = evaluate(env, params, args.episodes)
                row = {"dir": str(directory), "env": record["env"], "method": method,
                       "seed": record["seed"], "best": rank == 0, **check(result)}  # fmt: skip
                if rank == 0:
                    figure = directory / f"best_{method}_trajectory.png"
                    plot(result, figure, f"{record['env']}: best {method} (seed {record['seed']})")
                    row["figure"] = str(figure)
                checked.append(row)
                print(
                    f"{row['env']:>18} {method:>5} seed {row['seed']}: payoff "
                    f"{row['payoff']:+.3f} peak {row['peak_frequency_hz']:.2f} Hz band "
                    f"{row['band_met']} | offset {row['offset_rad']:.3f} {row['offset_met']} | std "
                    f"{row['std_rad']:.3f} {row['amplitude_met']}"
                )
            if args.all_seeds:
                met = {key: sum(r[key] for r in checked) for key in TARGET_KEYS}
                every = sum(all(r[key] for key in TARGET_KEYS) for r in checked)
                counts = ", ".join(f"{key[:-4]} {n}" for key, n in met.items())
                print(f"{'':>18} {method:>5}: of {len(checked)} seeds {counts}, all three {every}")
            rows += checked
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main(tyro.cli(Args))
