"""HPO on the swinging pendulum: does the search beat the env defaults at the same budget?

1. `tdpo_jax.hpo.run_search` on `pendulum_nlr_v1` (the default space: γ, C₂, δ_max, λ, σ₀ and the
   explorer's learning rate a factor 10 either side of the env's values; the defaults are trial 0).
2. The best settings and the env defaults retrained on held-out seeds (not used by the search),
   the same number of iterations (hence the same env steps), and scored after every iteration on
   the search's fixed initial states.

Writes under --out: the search's files (trials.json, best_config.json, best_trial.json,
hpo_progress.png), heldout.json and hpo_pendulum.png (trial objective vs trial with the best so
far; held-out curves of the defaults and the best).

    python experiments/hpo_pendulum.py --trials 40 --batch 8 --seeds 2 --iterations 100
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import matplotlib
import numpy as np
import tyro

from tdpo_jax import envs
from tdpo_jax.config import for_env
from tdpo_jax.hpo import Lanes, SearchSettings, run_search
from tdpo_jax.hpo.report import best_settings

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


@dataclasses.dataclass
class Args:
    """Search pendulum_nlr_v1, then compare the best settings with the defaults on new seeds."""

    env: str = "pendulum_nlr_v1"
    trials: int = 40
    batch: int = 8
    seeds: int = 2
    iterations: int = 100
    heldout_seeds: tuple[int, ...] = (100, 101, 102, 103)
    out: Path = Path("experiments/results/hpo_pendulum_nlr_v1")
    storage: str = "sqlite:///runs/hpo_pendulum_nlr_v1/hpo.db"


def heldout(env, settings: SearchSettings, best: dict, seeds: list[int]) -> dict:
    """Defaults and best, every seed, scored after each iteration (one program per setting)."""
    curves_settings = dataclasses.replace(
        settings, objective="best_last_k", last_k=settings.iterations
    )
    lanes = Lanes(env, curves_settings)
    config, base = for_env(env, **settings.fixed)
    best_floats = {k: v for k, v in best.items() if k in base._fields}
    start = time.perf_counter()
    arrays = lanes.run(config, [{}, best_floats], base, seeds)
    scores = arrays["scores"]  # [2, seeds, iterations]
    result = {"seeds": seeds, "wall_s": time.perf_counter() - start}
    for row, label in enumerate(("env_defaults", "best")):
        final = scores[row, :, -1]
        result[label] = {
            "final_score_per_seed": final.tolist(),
            "final_score_mean": float(final.mean()),
            "final_score_std": float(final.std()),
            "curves": scores[row].tolist(),
        }
    return result


def plot(trials: list[dict], held: dict, path: Path, title: str) -> None:
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.5))
    done = [t for t in trials if t["state"] == "COMPLETE"]
    numbers, values = [t["number"] for t in done], [t["value"] for t in done]
    ax.scatter(numbers, values, s=16, label="trial (mean of search seeds)")
    ax.step(numbers, np.maximum.accumulate(values), where="post", color="tab:red",
            label="best so far")  # fmt: skip
    default = [t for t in done if t.get("env_defaults")]
    if default:
        ax.scatter([default[0]["number"]], [default[0]["value"]], marker="*", s=180, color="k",
                   label="env defaults", zorder=3)  # fmt: skip
    ax.set_xlabel("trial")
    ax.set_ylabel("final normalised discounted payoff")
    ax.set_title(f"{title}: search")
    ax.legend(fontsize=8)
    for label, color in (("env_defaults", "k"), ("best", "tab:red")):
        curves = np.asarray(held[label]["curves"])
        for i, curve in enumerate(curves):
            bx.plot(np.arange(1, len(curve) + 1), curve, color=color, alpha=0.6,
                    label=label.replace("_", " ") if i == 0 else None)  # fmt: skip
    bx.set_xlabel("iteration")
    bx.set_ylabel("payoff on the fixed scoring states")
    bx.set_title(f"held-out seeds {held['seeds']}")
    bx.legend(fontsize=8)
    for axis in (ax, bx):
        axis.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args: Args) -> None:
    env = envs.make(args.env)
    settings = SearchSettings(
        env=args.env, env_options={}, iterations=args.iterations, seeds=args.seeds,
        objective="final", last_k=1, eval_episodes=16, eval_seed=0, eval_discount=None,
        fixed={}, space=(), x64=False, trials=args.trials, batch=args.batch, out_dir=args.out,
    )  # fmt: skip
    Path(args.storage.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    summary = run_search(env, settings, args.storage, f"tdpo-{args.env}")
    held = heldout(env, settings, best_settings(summary["best_settings"]), list(args.heldout_seeds))
    trials = json.loads((args.out / "trials.json").read_text())
    batch_s: dict[int, float] = {}  # a batch's trials all end together: its wall time
    for t in trials:
        if t.get("duration_s") is not None and "batch" in t:  # not a cut-off trial
            batch_s[t["batch"]] = max(batch_s.get(t["batch"], 0.0), t["duration_s"])
    search_s = sum(batch_s.values())  # over every session of a resumed study
    held.update(search_wall_s=search_s, device=str(jax.devices()[0].device_kind))
    held["search_best_value"], held["search_defaults_value"] = (
        summary["best_value"], summary.get("env_defaults_value"),
    )  # fmt: skip
    (args.out / "heldout.json").write_text(json.dumps(held, indent=1))
    plot(trials, held, args.out / "hpo_pendulum.png", args.env)
    for label in ("env_defaults", "best"):
        h = held[label]
        print(f"held-out {label}: {h['final_score_mean']:+.4f} ± {h['final_score_std']:.4f}")
    print(f"search {search_s:.0f} s, held-out runs {held['wall_s']:.0f} s")


if __name__ == "__main__":
    main(tyro.cli(Args))
