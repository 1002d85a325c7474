"""What a search leaves on disk: every trial, the best settings as a train config, and a plot.

Files under `SearchSettings.out_dir`, rewritten after every batch:
    trials.json         every trial of the study (value, settings, per-seed objectives, state)
    best_config.json    the best settings in a run directory's config.json layout ("env",
                        "env_options", "seed", "config", "hparams", "x64"): `train --config` input
    best_trial.json     the best trial, the search settings and the equivalent train command
    hpo_progress.png    objective per trial and the best so far

Each file is replaced whole (`files.write_atomic`): workers that share a study and an out_dir
rewrite them in turn, and a reader never sees half a file.
"""

from __future__ import annotations

import dataclasses
import io
import json
import shlex
from pathlib import Path
from typing import TYPE_CHECKING, Any

from brax.envs.base import Env

from tdpo_jax.config import for_env
from tdpo_jax.files import write_atomic

if TYPE_CHECKING:
    import optuna

    from tdpo_jax.hpo.settings import SearchSettings


def trial_rows(study: optuna.Study) -> list[dict[str, Any]]:
    """One JSON-ready dict per trial, in trial order; the empty surplus asks of workers that
    asked at the same moment (`hpo.claim_trials`) left out."""
    rows = []
    for trial in study.get_trials(deepcopy=False):
        if trial.user_attrs.get("surplus"):
            continue
        rows.append(
            {
                "number": trial.number,
                "state": trial.state.name,
                "value": trial.value,
                "params": trial.params,
                **trial.user_attrs,
                "duration_s": trial.duration.total_seconds() if trial.duration else None,
            }
        )
    return rows


def best_settings(trial_settings: dict[str, Any]) -> dict[str, Any]:
    """A trial's stored settings with JSON's lists back as tuples (hidden_sizes)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in trial_settings.items()}


def train_config(env: Env, settings: SearchSettings, values: dict[str, Any]) -> dict[str, Any]:
    """The run-directory config.json layout of `values` on top of the fixed settings."""
    config, hparams = for_env(env, **{**settings.fixed, **values})
    return {
        "env": settings.env,
        "env_options": settings.env_options,
        "seed": 0,
        "config": dataclasses.asdict(config),
        "hparams": hparams._asdict(),
        "x64": settings.x64,
    }


def train_command(settings: SearchSettings, values: dict[str, Any]) -> str:
    """`python -m tdpo_jax.train` flags that train with `values` and the fixed settings."""
    parts = ["python", "-m", "tdpo_jax.train", "--env", settings.env]
    parts += ["--iterations", str(settings.iterations)]
    for key, value in settings.env_options.items():
        parts += ["--env-option", f"{key}={value}"]
    if settings.x64:
        parts.append("--x64")
    for name, value in sorted({**settings.fixed, **values}.items()):
        parts.append("--" + name.replace("_", "-"))
        if isinstance(value, tuple | list):
            parts += [str(v) for v in value]
        else:  # repr keeps every digit of a float; tyro reads True/False and bare strings
            parts.append(value if isinstance(value, str) else repr(value))
    return shlex.join(parts)


def write_outputs(
    study: optuna.Study,
    env: Env,
    settings: SearchSettings,
    dims: list[Any],
    study_name: str,
) -> dict[str, Any]:
    """Writes the files of the module docstring; returns the summary in best_trial.json."""
    out = Path(settings.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = trial_rows(study)
    write_atomic(out / "trials.json", json.dumps(rows, indent=1))  # a kill keeps the last whole
    plot_progress(rows, out / "hpo_progress.png", title=f"{settings.env}: {study_name}")
    complete = [row for row in rows if row["state"] == "COMPLETE"]
    summary: dict[str, Any] = {
        "study_name": study_name,
        "search": settings.signature(),
        "dimensions": [dim._asdict() for dim in dims],
        "finished_trials": len(complete) + sum("failure" in row for row in rows),
        "failed_trials": sum("failure" in row for row in rows),
        "interrupted_trials": sum(row["state"] == "FAIL" and "failure" not in row for row in rows),
        "files": {name: str(out / name) for name in ("trials.json", "hpo_progress.png")},
    }
    defaults = [row for row in complete if row.get("env_defaults")]
    if defaults:
        summary["env_defaults_trial"] = defaults[0]["number"]
        summary["env_defaults_value"] = defaults[0]["value"]
    if not complete:
        return summary
    best = max(complete, key=lambda row: row["value"])
    values = best_settings(best["settings"])
    summary.update(
        best_value=best["value"],
        best_trial=best["number"],
        best_seed_objectives=best["seed_objectives"],
        best_settings=best["settings"],
        train_command=train_command(settings, values),
    )
    write_atomic(
        out / "best_config.json", json.dumps(train_config(env, settings, values), indent=2)
    )
    summary["files"]["best_config"] = str(out / "best_config.json")
    write_atomic(out / "best_trial.json", json.dumps(summary, indent=2))
    return summary


def format_best(summary: dict[str, Any]) -> str:
    """The closing lines: best value and settings, the defaults' value, the files, the command."""
    if "best_value" not in summary:
        return f"no trial finished successfully ({summary['failed_trials']} failed)"
    lines = [
        f"best: trial {summary['best_trial']}, objective {summary['best_value']:+.6g} "
        f"(per seed {', '.join(f'{v:+.4g}' for v in summary['best_seed_objectives'])})",
        "  " + ", ".join(f"{k}={v}" for k, v in summary["best_settings"].items()),
    ]
    if "env_defaults_value" in summary:
        lines.append(
            f"env defaults (trial {summary['env_defaults_trial']}): "
            f"{summary['env_defaults_value']:+.6g}"
        )
    lines.append(f"saved {summary['files']['best_config']}; train with it:")
    lines.append(f"  {summary['train_command']}")
    return "\n".join(lines)


def plot_progress(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """Objective of every finished trial against its number, with the running best."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [row for row in rows if row["state"] == "COMPLETE"]
    fig, ax = plt.subplots(figsize=(7, 4))
    if done:
        numbers = [row["number"] for row in done]
        values = [row["value"] for row in done]
        best = [max(values[: i + 1]) for i in range(len(values))]
        ax.scatter(numbers, values, s=14, color="tab:blue", label="trial (mean over seeds)")
        ax.step(numbers, best, where="post", color="tab:red", label="best so far")
        for row in done:
            if row.get("env_defaults"):
                ax.scatter([row["number"]], [row["value"]], marker="*", s=150, color="k",
                           label="env defaults", zorder=3)  # fmt: skip
    failed = sum("failure" in row for row in rows)
    ax.set_title(f"{title}" + (f" ({failed} failed trials)" if failed else ""), fontsize=10)
    ax.set_xlabel("trial")
    ax.set_ylabel("objective: normalised discounted payoff")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    image = io.BytesIO()
    fig.savefig(image, format="png", dpi=110)
    write_atomic(path, image.getvalue())
    plt.close(fig)
