"""Hyper-parameter search with Optuna's ask/tell: each batch of proposals is one vmapped program.

    python -m tdpo_jax.hpo --env pendulum_nlr_v1 --trials 48 --batch 8 --seeds 2 \\
        --iterations 200 --study sqlite:///hpo.db

Each batch asks Optuna's TPE sampler for B proposals and trains B × S lanes (every proposal on
the same S seeds, 0 … S−1) as one `jit(vmap(...))` of `trial.make_trial`: `HParams` are
pytree leaves, so float settings vary per lane. Static `TDPOConfig` settings (num_pairs, window,
…) change shapes, so proposals are grouped by their static values and each group is one program
(one compile per group and lane count, cached for later batches). A trial's value is its
objective averaged over the seeds (`trial`), and the study lives in any Optuna storage
(`hpo.storage`: an RDB URL or a journal file; stop and continue; `--trials` counts the study's
finished trials).

The sampler is Optuna's TPE with its defaults (as the paper, C.10.3) and the constant liar
(Optuna 5's default, set explicitly), which keeps the B proposals of one batch apart while their
results are pending, and the proposals of other workers of a shared study too. Each batch gets a
sampler seeded from the search's seed and the number of the batch's first trial
(`batch_sampler_seed`): a continued study goes on proposing new points instead of replaying the
first batches' (the seed used to be the same at every start), two workers sharing a study never
draw with the same seed (trial numbers are unique), and a study grown to N trials in several runs
equals the one grown in one run.

Several workers may share one study (`hpo.storage`): each asks only what the study still needs
(`claim_trials`), beats a heartbeat for its running trials and re-queues the trials of a worker
that stopped beating. Several processes may also form one worker (`tdpo_jax.processes`):
process 0 talks to the study and sends each batch's proposals to the others, and every process
trains its share of the batch's lanes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

import jax
import numpy as np
from brax.envs.base import Env

from tdpo_jax import counter, processes, sharding
from tdpo_jax.config import HParams, TDPOConfig, for_env
from tdpo_jax.hpo import report as hpo_report
from tdpo_jax.hpo import space as hpo_space
from tdpo_jax.hpo import storage as hpo_storage
from tdpo_jax.hpo.settings import SearchSettings
from tdpo_jax.hpo.trial import make_trial
from tdpo_jax.scoring import Scoring, scoring_for
from tdpo_jax.sweep import stack_lanes

try:
    import optuna
except ImportError as error:  # optuna is the [hpo] extra
    raise ImportError("tdpo_jax.hpo needs optuna: pip install 'tdpo-jax[hpo]'") from error

STALE_AFTER_S = 120.0
"""A RUNNING trial without a heartbeat for this long was cut off, and is asked again."""

SIGNATURE_WAIT_S = 10.0
"""How long a worker that loads a study just created by another waits for its signature."""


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


def batch_sampler_seed(seed: int, first_trial: int) -> int:
    """The TPE seed of the batch whose first trial is number `first_trial` (module docstring)."""
    return int(np.random.SeedSequence([seed, first_trial]).generate_state(1)[0])


def make_sampler(seed: int) -> optuna.samplers.TPESampler:
    return optuna.samplers.TPESampler(seed=seed, constant_liar=True)


def open_study(
    storage: str | optuna.storages.BaseStorage | None,
    study_name: str,
    settings: SearchSettings,
    *,
    first_params: dict[str, Any] | None = None,
    stale_after_s: float = STALE_AFTER_S,
) -> tuple[optuna.Study, list[int]]:
    """Creates or loads the study; returns it and the numbers of the cut-off trials re-queued.

    The worker that creates the study stores the settings' signature and then enqueues
    `first_params` (the env defaults: the paper's first guess), so only one worker of several
    started together enqueues them; a worker that loads a study waits a little for the
    signature, so that every one of them compares its settings with the study's.

    Raises:
      ValueError: the stored study was made with other settings (its signature differs), or
        the storage cannot be opened.
    """
    if isinstance(storage, str):
        storage = hpo_storage.open_storage(storage)
    sampler = make_sampler(settings.sampler_seed)
    try:
        study = optuna.create_study(
            storage=storage, study_name=study_name, sampler=sampler, direction="maximize"
        )
        created = True
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler)
        created = False
    signature = settings.signature()
    stored = None if created else _stored_signature(study)
    if stored is None:
        study.set_user_attr("signature", signature)
    elif stored != signature:
        diff = {k: (stored.get(k), v) for k, v in signature.items() if stored.get(k) != v}
        raise ValueError(
            f"study {study_name!r} was made with other settings (stored, now): {diff}; "
            "rerun with the stored settings, or start a new study with --study-name"
        )
    if created and first_params is not None:  # after the signature: see _stored_signature
        study.enqueue_trial(first_params, user_attrs={"env_defaults": True})
    if study.direction != optuna.study.StudyDirection.MAXIMIZE:
        raise ValueError(f"study {study_name!r} minimises; this search maximises its objective")
    return study, hpo_storage.requeue_stale(study, stale_after_s)


def _stored_signature(study: optuna.Study) -> dict[str, Any] | None:
    """The study's signature, waiting up to SIGNATURE_WAIT_S for a creator that is still
    setting it up (None after that: a creator that died; at once for a study that has trials
    but no signature: one made before signatures, since a creator stores it first)."""
    deadline = time.monotonic() + SIGNATURE_WAIT_S
    while (stored := study.user_attrs.get("signature")) is None and time.monotonic() < deadline:
        if study.get_trials(deepcopy=False):
            break  # trials but no signature: an old study, not one being set up
        time.sleep(0.2)
    return stored


def claim_trials(
    study: optuna.Study, want: int, target: int, stale_after_s: float = STALE_AFTER_S
) -> list[optuna.Trial]:
    """Asks up to `want` trials, no more than the study still needs: `target` minus its finished
    trials minus those running with a live heartbeat (this worker's and other workers').

    Workers that ask at the same moment can both see room for the last trials: `keep_within`
    then closes the ones beyond the target, so that no trial is trained twice or lost.
    """
    alive, _ = hpo_storage.running_trials(study, stale_after_s)
    room = target - counted_trials(study) - len(alive)
    if room <= 0:
        return []
    asked = [study.ask() for _ in range(min(want, room))]
    return keep_within(study, asked, target, stale_after_s)


def keep_within(
    study: optuna.Study, asked: list[optuna.Trial], target: int, stale_after_s: float
) -> list[optuna.Trial]:
    """The trials of `asked` among the study's first `target` (its finished trials, then the
    running ones in trial-number order); each other one is closed at once, before it has any
    parameter, as a FAIL trial marked `surplus` (not counted, left out of the reports)."""
    alive, _ = hpo_storage.running_trials(study, stale_after_s)
    finished = counted_trials(study)
    kept = []
    for trial in asked:
        if finished + sum(t.number <= trial.number for t in alive) <= target:
            kept.append(trial)
        else:
            trial.set_user_attr("surplus", True)
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
    return kept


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
        lanes = sharding.place_lanes(lanes, self.mesh)  # each process: its own devices' blocks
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
        outputs = sharding.gather_lanes(self.compiled[cache_key](*lanes), len(points))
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


class InFlight:
    """The trials this worker is training right now (`run_search(in_flight=...)`).

    A search cut off in its own thread (Ctrl-C as KeyboardInterrupt, a lost process) re-queues
    its batch's trials on the way out. A stop request served outside that thread
    (`rundir.signals.run_stoppable`, which leaves without waiting for the compiled batch) calls
    `requeue()` instead, so that the same command, run again at once, asks them again rather
    than waiting `stale_after_s` for their heartbeat to go stale.
    """

    def __init__(self) -> None:
        self.study: optuna.Study | None = None
        self.numbers: set[int] = set()

    def requeue(self) -> list[int]:
        """Fails and re-enqueues the trials in flight that are still running; their numbers."""
        if self.study is None or not self.numbers:
            return []
        cut = [t for t in self.study.get_trials() if t.number in self.numbers]
        return hpo_storage.requeue(self.study, cut)


def run_search(
    env: Env,
    settings: SearchSettings,
    storage: str | optuna.storages.BaseStorage | None,
    study_name: str,
    log: Callable[[str], None] = print,
    *,
    stale_after_s: float = STALE_AFTER_S,
    in_flight: InFlight | None = None,
) -> dict[str, Any]:
    """Runs batches until the study holds `settings.trials` finished trials; writes the outputs.

    Several workers (commands, machines) may run it on one study at once: each asks only what
    the study still needs, waits while the last trials are the other workers' and takes over
    those whose worker stops beating (`stale_after_s`). In a group of processes
    (`tdpo_jax.processes`) every process calls it: process 0 talks to the study and writes the
    outputs, the others train their share of each batch.

    `in_flight`, if given, holds the trials of the batch that trains (process 0 only).

    Returns:
      `report.write_outputs`'s summary (best value, settings, command, file paths); on a
      process other than 0, {"process": its index, "batches": the batches it trained}.
    """
    settings.check()
    if not stale_after_s > 0:
        raise ValueError(f"stale_after_s={stale_after_s} must be > 0 (seconds)")
    dims = dimensions(env, settings)
    lanes = Lanes(env, settings)
    if jax.process_index() != 0:
        return _follow(lanes)
    in_flight = InFlight() if in_flight is None else in_flight
    return _lead(env, settings, dims, lanes, storage, study_name, log, stale_after_s, in_flight)


def _lead(
    env, settings, dims, lanes, storage, study_name, log, stale_after_s, in_flight
) -> dict[str, Any]:
    """Process 0's (or the only process's) part of `run_search`. What only process 0 does runs
    `_alone()`: the other processes of a group wait for its next message meanwhile."""
    with _alone():
        first = None
        if settings.enqueue_defaults:  # the paper seeded its HPO with the central setting (C.10.1)
            first = hpo_space.search_params(dims, _env_values(env, settings, dims))
        study, requeued = open_study(
            storage, study_name, settings, first_params=first, stale_after_s=stale_after_s
        )
        log(f"study {study_name!r} in {hpo_storage.describe(storage)}; searching:")
        for line in hpo_space.describe(dims):
            log(f"  {line}")
        if requeued:
            log(f"re-queued trial(s) {requeued}, cut off in an interrupted search")
        worker = f"{socket.gethostname()}:{os.getpid()}"
        trials = study.get_trials(deepcopy=False)
        batch = max((t.user_attrs.get("batch", 0) for t in trials), default=0)
    beat_s = stale_after_s / 4
    while True:
        with _alone():
            if again := hpo_storage.requeue_stale(study, stale_after_s):
                log(f"re-queued trial(s) {again}: their worker gave no sign for {stale_after_s} s")
            trials = claim_trials(study, settings.batch, settings.trials, stale_after_s)
            in_flight.study, in_flight.numbers = study, {t.number for t in trials}
            if not trials and counted_trials(study) >= settings.trials:
                break
        if not trials:  # the last trials are other workers': wait, take over the cut-off ones
            _announce({"wait": True})
            time.sleep(min(beat_s, 5.0))
            continue
        batch += 1
        start, compile_before = time.perf_counter(), lanes.compile_s
        try:
            with _alone():
                seed = batch_sampler_seed(settings.sampler_seed, trials[0].number)
                study.sampler = make_sampler(seed)
                proposals = [hpo_space.suggest(trial, dims) for trial in trials]
            _announce({"proposals": proposals})
            with hpo_storage.Heartbeat(trials, interval_s=beat_s) as heartbeat:
                results, num_groups = evaluate_batch(lanes, _decoded(proposals))
        except BaseException:  # cut off here (Ctrl-C, a lost process): ask them again at once
            cut = {t.number for t in trials}
            hpo_storage.requeue(study, [t for t in study.get_trials() if t.number in cut])
            raise
        with _alone():
            for trial, proposal, result in zip(trials, proposals, results, strict=True):
                if trial.number in heartbeat.lost:
                    log(f"trial {trial.number} was taken over by another worker; result dropped")
                    continue
                trial.set_user_attr("settings", json.loads(json.dumps(proposal)))
                trial.set_user_attr("worker", worker)
                tell(study, trial, result, batch)
            in_flight.numbers = set()
            hpo_report.write_outputs(study, env, settings, dims, study_name)  # a cut run keeps
            log(_progress_line(study, trials, num_groups, start, lanes.compile_s - compile_before))
    _announce({"done": True})
    summary = hpo_report.write_outputs(study, env, settings, dims, study_name)
    log(hpo_report.format_best(summary))
    return summary


@contextlib.contextmanager
def _alone() -> Iterator[None]:
    """Work of process 0 alone: if it fails, the other processes (waiting for the next message)
    are told to stop with the reason instead of waiting for ever."""
    try:
        yield
    except Exception as error:
        _announce({"error": (str(error).strip().splitlines() or [type(error).__name__])[0]})
        raise


def _follow(lanes: Lanes) -> dict[str, Any]:
    """A process other than 0: trains its share of every batch process 0 announces."""
    batches = 0
    while True:
        message = processes.broadcast(None)
        if "error" in message:
            raise ValueError(f"process 0 stopped the search: {message['error']}")
        if message.get("done"):
            return {"process": jax.process_index(), "batches": batches}
        if "proposals" in message:
            evaluate_batch(lanes, _decoded(message["proposals"]))
            batches += 1


def _announce(message: dict[str, Any]) -> None:
    """Process 0's message to the other processes of a group (nothing with one process)."""
    if jax.process_count() > 1:
        processes.broadcast(message)


def _decoded(proposals: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Proposals as every process sees them after the broadcast (JSON's lists as tuples)."""
    return [{k: tuple(v) if isinstance(v, list) else v for k, v in p.items()} for p in proposals]


def _env_values(env: Env, settings: SearchSettings, dims: list) -> dict[str, Any]:
    config, hparams = for_env(env, **settings.fixed)
    values = {**dataclasses.asdict(config), **hparams._asdict()}
    values["hidden_sizes"] = tuple(values["hidden_sizes"])
    return {dim.name: values[dim.name] for dim in dims}


def counted_trials(study: optuna.Study) -> int:
    """Trials that count towards --trials: complete, or failed with a reason (not cut off, not
    a surplus ask)."""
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
