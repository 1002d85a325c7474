"""Every checkpoint of a leg run scored on the same fixed initial states, state by state.

The headline run's final policy scores below its own policy of 254 iterations earlier, and the
mean hides why (one state of 64 fails outright, or all of them a little?). This scores the
policy of each checkpoint of the run (`tdpo_jax.rundir.checkpoint.checkpoint_policy`, what
`python -m tdpo_jax.evaluate --policy <run>/checkpoint/<iteration>` reads) and the reference's
final agent on the states `python -m tdpo_jax.evaluate --seed 0` uses, and prints per
checkpoint the mean, median, worst and how many states fail (payoff below --fail, the level of
the untrained policy's −77 being a leg that never stands), then writes every state's payoff
as JSON and draws them against the iteration.

    .venv/bin/python experiments/leg_checkpoints_evaluate.py .runs/leg_headline \
        --json experiments/results/leg_headline/checkpoints_evaluate.json \
        --plot experiments/results/leg_headline/checkpoints_evaluate.png

float32, about 20 s a checkpoint on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import numpy as np

from tdpo_jax import envs
from tdpo_jax.evaluate import episode_scores
from tdpo_jax.policy import load_policy
from tdpo_jax.rundir.checkpoint import checkpoint_policy
from tdpo_jax.scoring import scoring_for

REFERENCE = Path("experiments/reference_agents/leg_4khz_step39997440000.npz")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fail", type=float, default=-30.0, help="payoff below this: failed")
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--plot", type=Path)
    args = parser.parse_args()

    env = envs.make("leg")
    scoring = scoring_for(env, args.episodes, args.seed)
    key = jax.random.PRNGKey(args.seed)  # the states of `evaluate --seed`
    steps = sorted(int(p.name) for p in (args.run_dir / "checkpoint").iterdir() if p.name.isdigit())
    policies = {step: checkpoint_policy(args.run_dir / "checkpoint" / str(step)) for step in steps}
    counted = _counted_steps(args.run_dir)
    rows = []
    for name, params in [*policies.items(), ("reference final agent", load_policy(REFERENCE))]:
        scores = episode_scores(env, params, key, args.episodes, scoring.horizon, scoring.discount)
        values = scores["normalized_discounted_payoff"]
        row = {
            "iteration": name if isinstance(name, int) else None,
            "policy": str(name),
            "counted_steps": counted.get(name) if isinstance(name, int) else 39997440000,
            "mean": float(values.mean()),
            "median": float(np.median(values)),
            "min": float(values.min()),
            "failed_states": int((values < args.fail).sum()),
            "payoffs": values.tolist(),
        }
        rows.append(row)
        print(
            f"{row['policy']:>22s}  mean {row['mean']:8.3f}  median {row['median']:8.3f}  "
            f"min {row['min']:8.2f}  states below {args.fail:g}: {row['failed_states']}",
            flush=True,
        )
    final = args.run_dir / "policy.npz"
    if final.is_file() and steps:  # the run's policy.npz is its last checkpoint's policy
        same = jax.tree.map(np.array_equal, load_policy(final), policies[steps[-1]])
        print(f"policy.npz is checkpoint {steps[-1]}'s policy: {all(jax.tree.leaves(same))}")
    args.json.write_text(
        json.dumps(
            {"run_dir": str(args.run_dir), "episodes": args.episodes, "seed": args.seed,
             "fail_below": args.fail, "dtype": "float32", "rows": rows},
            indent=1,
        )
        + "\n"
    )  # fmt: skip
    if args.plot:
        _plot(rows, args.fail, args.plot)


def _counted_steps(run_dir: Path) -> dict[int, int]:
    counted = {}
    with open(run_dir / "metrics.jsonl") as lines:
        for line in lines:
            row = json.loads(line)
            counted[row["iteration"]] = row["counted_steps"]
    return counted


def _plot(rows: list[dict], fail: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.2))
    labels = []
    for x, row in enumerate(rows):
        values = np.asarray(row["payoffs"])
        jitter = np.linspace(-0.25, 0.25, len(values))
        ax.scatter(
            x + jitter, values, s=8, alpha=0.6, color="C3" if row["iteration"] is None else "C0"
        )
        ax.plot([x - 0.35, x + 0.35], [row["mean"]] * 2, color="k", lw=1.5)
        ax.plot([x - 0.35, x + 0.35], [row["median"]] * 2, color="k", lw=1, ls=":")
        labels.append(row["policy"] if row["iteration"] is None else f"it {row['iteration']}")
    ax.axhline(fail, color="grey", lw=0.8, ls="--")
    ax.set_xticks(range(len(rows)), labels, rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("normalised payoff per state")
    ax.set_title("each checkpoint's policy on the same 64 initial states (— mean, ··· median)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
