"""Collects the stand-up pendulum runs into one JSON and draws the old-vs-new-defaults figure.

    python experiments/pendulum_results.py RUN_DIR   # RUN_DIR: pendulum_tdpo.py / _diagnostics.py
                                                     # outputs (*.json)

Writes experiments/results/pendulum_tdpo_cpu.json: per run its settings, every lane's final
payoff on the env's metric and its evaluation curve, and per setting the mean ± std over seeds
and the step-size diagnostics (line-search coefficient, trust-region activity, CG residual); and
experiments/results/pendulum_tdpo_cpu.png: evaluated payoff against env steps, old vs new
defaults, every seed, with PPO's payoff from issue 9.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).parent / "results"
PPO_PENDULUM = {
    "payoff": -1.269,
    "std": 0.005,
    "env_steps": 1.5e7,
    "source": "issue 9 (Brax PPO, "
    "γ 0.95, 3 seeds, 1.5·10⁷ env steps, scored with tdpo_jax.evaluate)",
}


def setting_label(point: dict[str, Any], grid: dict[str, Any]) -> str:
    return ", ".join(f"{k}={point[k]:g}" for k in grid) or "-"


def compact_run(run: dict[str, Any]) -> dict[str, Any]:
    """A run's settings, lanes (final payoff, eval curve) and per-setting summaries."""
    curves, grid = run["curves"], run["grid"]
    base_c2 = run["base_hparams"]["wasserstein_coef"]
    groups: dict[str, dict[str, list]] = {}
    lanes = []
    for lane, point in enumerate(run["points"]):
        label = setting_label(point, grid)
        c2 = point.get("wasserstein_coef", base_c2)
        coef = np.asarray(curves["line_search_coef"][lane])
        residual = np.sqrt(np.asarray(curves["cg_residual_sq_final"][lane]))
        gradient = np.asarray(curves["gradient_norm"][lane])
        alpha = np.asarray(curves["max_step_scale"][lane])
        std = np.asarray(curves["exploration_std"][lane]).reshape(len(coef), -1)[:, 0]
        group = groups.setdefault(label, {k: [] for k in ("final", "coef", "binds", "cg", "std")})
        group["final"].append(point["final_eval_payoff"])
        group["coef"].append(coef)
        group["binds"].append(np.mean(alpha < 0.999 / c2))
        group["cg"].append(np.median(residual / np.maximum(gradient, 1e-30)))
        group["std"].append(std[-1])
        # runs made before the script evaluated in chunks have only the final evaluation
        evals = run.get("eval_curves")
        lanes.append({**point, "eval_curve": np.round(evals[lane], 4).tolist() if evals else []})
    settings = {}
    for label, g in groups.items():
        coef = np.concatenate(g["coef"])
        settings[label] = {
            "final_payoff_mean": float(np.mean(g["final"])),
            "final_payoff_std": float(np.std(g["final"])),
            "seeds": len(g["final"]),
            "line_search_coef_median": float(np.median(coef)),
            "line_search_coef_is_1": float(np.mean(coef == 1.0)),
            "line_search_coef_is_0": float(np.mean(coef == 0.0)),
            "trust_region_binds": float(np.mean(g["binds"])),
            "cg_relative_residual_median": float(np.median(g["cg"])),
            "final_exploration_std_mean": float(np.mean(g["std"])),
        }
    keep = (
        "env",
        "settings",
        "grid",
        "config",
        "base_hparams",
        "metric",
        "iterations",
        "env_steps_per_iteration",
        "eval_every",
        "train_s",
        "compile_and_run_s",
        "device",
    )
    # the accepted step c·α_max, median over all lanes, at every curve_stride-th iteration
    step_median = np.median(np.asarray(curves["step_scale"]), axis=0)
    return {
        **{k: run[k] for k in keep if k in run},
        "by_setting": settings,
        "lanes": lanes,
        "curve_stride": run["curve_stride"],
        "step_scale_median": step_median.tolist(),
    }


def plot(runs: dict[str, dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(17, 4.4))
    styles = {
        "val_old": ("old defaults: γ 0.99, C₂ 125, 24 line-search states", "tab:red"),
        "val_new": ("new defaults: γ 0.95, C₂ 12.5, 8 line-search states", "tab:blue"),
    }
    for name, (label, color) in styles.items():
        run = runs.get(name)
        if run is None:
            continue
        per_eval = run["eval_every"] * run["env_steps_per_iteration"]
        curves = np.array([lane["eval_curve"] for lane in run["lanes"]])
        steps = np.arange(curves.shape[1]) * per_eval
        step_scale = np.asarray(run["step_scale_median"])
        iterations = np.arange(1, len(step_scale) + 1) * run["curve_stride"]
        window = np.ones(10) / 10  # a 10-point running mean: the chosen c jumps by decades
        axes[2].semilogy(
            iterations[9:] * run["env_steps_per_iteration"],
            np.convolve(step_scale, window, mode="valid"),
            color=color,
        )
        for ax in axes[:2]:
            for curve in curves:
                ax.plot(steps, curve, color=color, lw=0.6, alpha=0.4)
            ax.plot(
                steps,
                np.median(curves, axis=0),
                color=color,
                lw=2,
                label=f"{label} (median of {len(curves)} seeds)",
            )
    for ax in axes[:2]:
        ax.axhline(
            PPO_PENDULUM["payoff"],
            color="k",
            ls="--",
            lw=1,
            label="Brax PPO at 1.5·10⁷ steps (issue 9)",
        )
        ax.axvline(PPO_PENDULUM["env_steps"], color="k", ls=":", lw=1)
        ax.set_xlabel("env steps (DeVine + line search)")
        ax.set_ylabel("normalised payoff, γ 0.99, 64 fixed states")
        ax.grid(alpha=0.3)
    axes[1].set_ylim(-1.6, -1.2)
    axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_title("TDPO on `pendulum`: old vs new env defaults")
    axes[1].set_title("zoom near the optimum")
    axes[2].axvline(PPO_PENDULUM["env_steps"], color="k", ls=":", lw=1)
    axes[2].set_xlabel("env steps (DeVine + line search)")
    axes[2].set_ylabel("accepted step c·α_max (seed median)")
    axes[2].set_title("the line search shrinks the old defaults' steps")
    axes[2].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    run_dir = Path(sys.argv[1])
    runs, diagnostics = {}, {}
    for file in sorted(run_dir.glob("*.json")):
        data = json.loads(file.read_text())
        if "rows" in data:
            diagnostics[file.stem] = data
        elif "points" in data:
            runs[file.stem] = compact_run(data)
    out = {
        "ppo_reference": PPO_PENDULUM,
        "runs": runs,
        "diagnostics": diagnostics,
        "device": "2-core CPU of the dev machine, shared with 4 other engineers",
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "pendulum_tdpo_cpu.json").write_text(json.dumps(out, indent=1))
    plot(runs, RESULTS / "pendulum_tdpo_cpu.png")
    for name, run in runs.items():
        for label, s in run["by_setting"].items():
            print(
                f"{name:14s} {label:40s} {s['final_payoff_mean']:+.4f} ± "
                f"{s['final_payoff_std']:.4f} ({s['seeds']}) c̃ {s['line_search_coef_median']:.2g}"
            )


if __name__ == "__main__":
    main()
