"""Hyper-parameter search with Optuna's ask/tell: each batch of proposals is one vmapped program.

    python -m tdpo_jax.hpo --env pendulum_nlr_v1 --trials 48 --batch 8 --seeds 2 \\
        --iterations 200 --study sqlite:///hpo.db

Each batch asks Optuna's TPE sampler for B proposals and trains B × S lanes (every proposal on
the same S seeds, 0 … S−1) as one `jit(vmap(...))` of `trial.make_trial`: `HParams` are
pytree leaves, so float settings vary per lane. Static `TDPOConfig` settings (num_pairs, window,
…) change shapes, so proposals are grouped by their static values and each group is one program
(one compile per group and lane count, cached for later batches). A trial's value is its
objective averaged over the seeds (`trial`), and the study lives in any Optuna storage
(SQLite: stop and continue; `--trials` counts the study's finished trials).

The sampler is Optuna's TPE with its defaults (as the paper, C.10.3) and the constant liar
(Optuna 5's default, set explicitly), which keeps the B proposals of one batch apart while their
results are pending.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from brax.envs.base import Env

from tdpo_jax import counter, sharding
from tdpo_jax.config import HParams, TDPOConfig, for_env
from tdpo_jax.hpo import report as hpo_report
from tdpo_jax.hpo import space as hpo_space
from tdpo_jax.hpo.settings import SearchSettings
from tdpo_jax.hpo.trial import make_trial
from tdpo_jax.scoring import Scoring, scoring_for
from tdpo_jax.sweep import stack_lanes

try:
    import optuna
except ImportError as error:  # optuna is the [hpo] extra
    raise ImportError("tdpo_jax.hpo needs optuna: pip install 'tdpo-jax[hpo]'") from error


def dimensions(env: Env, settings: SearchSettings) -> list[hpo_space.Dimension]:
    """The checked search space of `settings` (the default one when no spec is given)."""
    _, base = for_env(env, **settings.fixed)
    specs = settings.space
    dims = [hpo_space.parse_dimension(s) for s in specs] or hpo_space.default_space(
        base, settings.fixed
    )
    if not dims:
        raise ValueError("nothing to search: every default dimension is fixed by --set")
    hpo_space.check_space(dims, env, settings.fixed)
    return dims


def scoring(env: Env, settings: SearchSettings) -> Scoring:
    """The objective's scoring rollouts: the env's metric (its horizon and, unless
    `eval_discount` is set, its payoff discount: `tdpo_jax.scoring.env_metric`), as evaluate and
    compare score, whatever discount a trial trains at."""
    return scoring_for(
        env, settings.eval_episodes, settings.eval_seed, discount=settings.eval_discount,
        env_name=settings.env,
    )  # fmt: skip


def open_study(
    storage: str | None, study_name: str, settings: SearchSettings
) -> tuple[optuna.Study, int]:
    """Creates or loads the study; returns it and the number of interrupted trials re-queued.

    Raises:
      ValueError: the stored study was made with other settings (its signature differs).
    """
    sampler = optuna.samplers.TPESampler(seed=settings.sampler_seed, constant_liar=True)
    study = optuna.create_study(
        storage=storage,
        study_name=study_name,
        sampler=sampler,
        direction="maximize",
        load_if_exists=True,
    )
    signature = settings.signature()
    stored = study.user_attrs.get("signature")
    if stored is None:
        study.set_user_attr("signature", signature)
    elif stored != signature:
        diff = {k: (stored.get(k), v) for k, v in signature.items() if stored.get(k) != v}
        raise ValueError(
            f"study {study_name!r} was made with other settings (stored, now): {diff}; "
            "rerun with the stored settings, or start a new study with --study-name"
        )
    # A trial left RUNNING was cut off (Ctrl-C, a lost session): fail it (without a "failure"
    # reason, so it does not count as finished) and ask its point again.
    stale = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
    for trial in stale:
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(trial.params, user_attrs={"requeued_from": trial.number})
    return study, len(stale)


class Lanes:
    """Compiled trial programs, one per (static config, lane count), reused across batches."""

    def __init__(self, env: Env, settings: SearchSettings) -> None:
        self.env, self.settings = env, settings
        self.scoring = scoring(env, settings)
        self.mesh = sharding.lane_mesh(settings.devices)
        self.compiled: dict[tuple[TDPOConfig, int], Any] = {}
        self.compile_s = 0.0

    def run(
        self,
        config: TDPOConfig,
        proposals: list[dict[str, Any]],
        base: HParams,
        seeds: list[int] | None = None,
    ) -> dict[str, np.ndarray]:
        """Trains every proposal × seed (default 0 … S−1); returns arrays [proposals, seeds, …].

        Returns:
          "seed_objectives" [P, S], "scores" [P, S, k] (the score after each scored iteration),
          "final_training_payoff" [P, S], "env_steps" [P, S].
        """
        seeds = list(range(self.settings.seeds)) if seeds is None else seeds
        points = [{"seed": seed, **p} for p in proposals for seed in seeds]
        lanes = stack_lanes(points, base)  # (keys, hparams), padded to a multiple of the devices
        lanes = sharding.pad_lanes(lanes, sharding.padded_size(len(points), self.mesh.size))
        cache_key = (config, len(points))
        if cache_key not in self.compiled:
            start = time.perf_counter()
            trial = make_trial(
                self.env, config, self.settings.iterations, self.scoring, self.settings.last_k
            )
            trial = jax.vmap(trial)
            program = sharding.shard_lanes(trial, self.mesh).lower(*lanes).compile()
            self.compiled[cache_key] = program
            self.compile_s += time.perf_counter() - start
        outputs = self.compiled[cache_key](*lanes)
        outputs = jax.device_get(sharding.drop_padding(outputs, len(points)))
        shape = (len(proposals), len(seeds))
        scores = np.asarray(outputs.scores, np.float64).reshape(*shape, -1)
        per_seed = scores[..., -1] if self.settings.objective == "final" else scores.max(-1)
        return {
            "seed_objectives": per_seed,
            "scores": scores,
            "final_training_payoff": np.asarray(outputs.training_payoff)[:, -1].reshape(shape),
            "env_steps": counter.to_int(outputs.env_steps).reshape(shape),
        }


def evaluate_batch(
    lanes: Lanes, proposals: list[dict[str, Any]]
) -> tuple[list[dict[str, Any]], int]:
    """Results of a batch (one per proposal, in order) and the number of static groups."""
    settings, env = lanes.settings, lanes.env
    groups: dict[tuple, list[int]] = {}
    for index, proposal in enumerate(proposals):
        static = tuple((k, v) for k, v in sorted(proposal.items()) if k in hpo_space.STATIC_FIELDS)
        groups.setdefault(static, []).append(index)
    results: list[dict[str, Any]] = [{} for _ in proposals]
    for static, members in groups.items():
        try:
            config, base = for_env(env, **{**settings.fixed, **dict(static)})
        except ValueError as error:  # a combination no single range check sees (K ∤ N)
            for index in members:
                results[index] = {"failure": str(error)}
            continue
        floats = [{k: v for k, v in proposals[i].items() if k in HParams._fields} for i in members]
        arrays = lanes.run(config, floats, base)
        for row, index in enumerate(members):
            results[index] = {name: values[row].tolist() for name, values in arrays.items()}
    return results, len(groups)


def tell(study: optuna.Study, trial: optuna.Trial, result: dict[str, Any], batch: int) -> None:
    """Records one trial: its value (mean over seeds) or a failure with the reason."""
    trial.set_user_attr("batch", batch)
    for name, value in result.items():
        trial.set_user_attr(name, value)
    objectives = result.get("seed_objectives")
    if objectives is None or not np.all(np.isfinite(objectives)):
        trial.set_user_attr("failure", result.get("failure", "non-finite payoff"))
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
    else:
        study.tell(trial, float(np.mean(objectives)))


def run_search(
    env: Env,
    settings: SearchSettings,
    storage: str | None,
    study_name: str,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Runs batches until the study holds `settings.trials` finished trials; writes the outputs.

    Returns:
      `report.write_outputs`'s summary (best value, settings, command, file paths).
    """
    settings.check()
    dims = dimensions(env, settings)
    study, requeued = open_study(storage, study_name, settings)
    log(f"study {study_name!r} in {storage or 'memory (not resumable)'}; searching:")
    for line in hpo_space.describe(dims):
        log(f"  {line}")
    if requeued:
        log(f"re-queued {requeued} trial(s) left running by an interrupted search")
    if settings.enqueue_defaults and not study.trials:
        defaults = hpo_space.search_params(dims, _env_values(env, settings, dims))
        if defaults is not None:  # the paper seeded its HPO with the central setting (C.10.1)
            study.enqueue_trial(defaults, user_attrs={"env_defaults": True})
    lanes = Lanes(env, settings)
    batch = max((t.user_attrs.get("batch", 0) for t in study.get_trials(deepcopy=False)), default=0)
    while (done := counted_trials(study)) < settings.trials:
        batch += 1
        start, compile_before = time.perf_counter(), lanes.compile_s
        trials = [study.ask() for _ in range(min(settings.batch, settings.trials - done))]
        proposals = [hpo_space.suggest(trial, dims) for trial in trials]
        results, num_groups = evaluate_batch(lanes, proposals)
        for trial, proposal, result in zip(trials, proposals, results, strict=True):
            trial.set_user_attr("settings", json.loads(json.dumps(proposal)))
            tell(study, trial, result, batch)
        hpo_report.write_outputs(study, env, settings, dims, study_name)  # a cut run keeps these
        log(_progress_line(study, trials, num_groups, start, lanes.compile_s - compile_before))
    summary = hpo_report.write_outputs(study, env, settings, dims, study_name)
    log(hpo_report.format_best(summary))
    return summary


def _env_values(env: Env, settings: SearchSettings, dims: list) -> dict[str, Any]:
    config, hparams = for_env(env, **settings.fixed)
    values = {**dataclasses.asdict(config), **hparams._asdict()}
    values["hidden_sizes"] = tuple(values["hidden_sizes"])
    return {dim.name: values[dim.name] for dim in dims}


def counted_trials(study: optuna.Study) -> int:
    """Trials that count towards --trials: complete, or failed with a reason (not cut off)."""
    return sum(
        t.state == optuna.trial.TrialState.COMPLETE
        or (t.state == optuna.trial.TrialState.FAIL and "failure" in t.user_attrs)
        for t in study.get_trials(deepcopy=False)
    )


def _progress_line(
    study: optuna.Study, trials: list, groups: int, start: float, compile_s: float
) -> str:
    finished = {t.number: t for t in study.get_trials(deepcopy=False)}
    values = [finished[t.number].value for t in trials if finished[t.number].value is not None]
    batch_best = f"{max(values):+.5f}" if values else "none"
    failed = len(trials) - len(values)
    try:
        best = f"{study.best_value:+.5f} (trial {study.best_trial.number})"
    except ValueError:
        best = "none yet"
    return (
        f"trials {trials[0].number}-{trials[-1].number} | {groups} group(s) | "
        f"{time.perf_counter() - start:.1f} s ({compile_s:.1f} s compiling) | "
        f"batch best {batch_best}{f' ({failed} failed)' if failed else ''} | study best {best} | "
        f"{counted_trials(study)} finished"
    )
