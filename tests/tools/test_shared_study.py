"""Studies shared by several workers (hpo/storage.py, claim_trials): any Optuna storage, no trial
asked twice or lost, a dead worker's trials asked again, and a continued study that goes on
proposing new points (issue 19, case 3)."""

import dataclasses
import json
import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor

import optuna
import pytest
from support.cli import run_module, start_module
from support.settings import SMALL
from support.toy_envs import SmoothOscillator

from tdpo_jax import hpo
from tdpo_jax.hpo import SearchSettings, counted_trials, keep_within, run_search
from tdpo_jax.hpo import storage as hpo_storage
from tdpo_jax.hpo.report import trial_rows

HPO = ["--env", "pendulum", "--iterations", "1", "--seeds", "2", "--eval-episodes", "2",
       "--batch", "2", "--space", "cg_damping=0.01:1",
       "--set", "horizon=20", "num_pairs=4", "line_search_states=2"]  # fmt: skip


def settings(**changes):
    base = SearchSettings(
        env="smooth", env_options={}, iterations=2, seeds=1, objective="final", last_k=1,
        eval_episodes=3, eval_seed=0, eval_discount=None, fixed=SMALL,
        space=("cg_damping=0.01:4",), x64=False, trials=4, batch=2,
    )  # fmt: skip
    return dataclasses.replace(base, **changes)


def load(path, name="tdpo-pendulum"):
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(path)))
    return optuna.load_study(study_name=name, storage=storage)


def test_a_continued_study_proposes_new_points_and_equals_one_grown_at_once(tmp_path, monkeypatch):
    """--trials 4, then --trials 6 on the same storage: trials 4-5 are new points (they used to
    repeat trials 0-1: the sampler was seeded alike at every start); and the study equals one
    run to 6 trials at once (each batch's seed comes from its first trial number)."""
    compiled = {}  # the three searches share one compiled program (the test's time is compiling)

    class SharedLanes(hpo.Lanes):
        def __init__(self, *args):
            super().__init__(*args)
            self.compiled = compiled

    monkeypatch.setattr(hpo, "Lanes", SharedLanes)
    env = SmoothOscillator(horizon=10, fixed_init=False)
    quiet = dict(log=lambda _: None)
    search = settings(out_dir=tmp_path / "out", enqueue_defaults=False, iterations=1)
    continued = f"sqlite:///{tmp_path / 'continued.db'}"
    run_search(env, search, continued, "s", **quiet)
    run_search(env, dataclasses.replace(search, trials=6), continued, "s", **quiet)
    at_once = f"journal:{tmp_path / 'at_once.log'}"
    run_search(env, dataclasses.replace(search, trials=6), at_once, "s", **quiet)
    studies = [
        optuna.load_study(study_name="s", storage=continued),
        load(tmp_path / "at_once.log", "s"),
    ]
    params = [[t.params["cg_damping"] for t in study.trials] for study in studies]
    assert len(set(params[0])) == 6  # no point proposed twice
    assert params[0] == params[1]
    assert [t.value for t in studies[0].trials] == [t.value for t in studies[1].trials]


def test_asks_beyond_the_target_are_closed_as_surplus_and_left_out():
    """Two workers that saw room for the last trials at once and asked 3 each (numbers
    interleaved): the first 4 asks by number are kept, the others closed before they have
    parameters, not counted and not in the reports."""
    study = optuna.create_study(direction="maximize")
    done = study.ask()
    study.tell(done, 1.0)  # one finished trial: 3 more to a target of 4
    asks = [study.ask() for _ in range(6)]  # numbers 1 … 6
    a, b = asks[0::2], asks[1::2]  # worker A: 1, 3, 5; worker B: 2, 4, 6
    kept = keep_within(study, a, 4, stale_after_s=60) + keep_within(study, b, 4, stale_after_s=60)
    assert sorted(t.number for t in kept) == [1, 2, 3]
    states = {t.number: (t.state.name, t.user_attrs.get("surplus")) for t in study.trials}
    assert states[4] == states[5] == states[6] == ("FAIL", True)
    assert counted_trials(study) == 1
    assert [row["number"] for row in trial_rows(study)] == [0, 1, 2, 3]


def test_a_trial_without_a_heartbeat_for_too_long_is_asked_again_once():
    study = optuna.create_study(direction="maximize")
    dead, alive = study.ask(), study.ask()
    dead.suggest_float("x", 0.0, 1.0)
    with hpo_storage.Heartbeat([alive], interval_s=60):
        pass
    dead.set_user_attr(hpo_storage.HEARTBEAT_ATTR, time.time() - 100)
    fresh, stale = hpo_storage.running_trials(study, stale_after_s=50)
    assert [t.number for t in fresh] == [1] and [t.number for t in stale] == [0]
    assert hpo_storage.requeue(study, stale) == [0]
    assert hpo_storage.requeue(study, stale) == []  # a second worker finds it failed already
    waiting = study.get_trials(states=(optuna.trial.TrialState.WAITING,))
    assert [t.user_attrs["requeued_from"] for t in waiting] == [0]
    assert waiting[0].system_attrs["fixed_params"] == dead.params


@pytest.mark.parametrize(
    "url, message",
    [
        (
            "hpo.db",
            "not a database URL; for SQLite: sqlite:///hpo.db, or a journal file: journal:hpo.db",
        ),
        ("nosuch://x", "cannot be opened: NoSuchModuleError"),
        ("postgresql://nobody@localhost/none", "cannot be opened:"),
        ("sqlite:////proc/none/x.db", "cannot be opened:"),
        ("journal:{tmp}", "cannot be opened: IsADirectoryError"),
        ("journal:/proc/none/x.log", "cannot be opened:"),
    ],
)
def test_a_storage_that_cannot_be_opened_is_one_clear_error(url, message, tmp_path):
    start = time.monotonic()
    with pytest.raises(ValueError, match=f"^--storage .*{message}") as error:
        hpo_storage.open_storage(url.format(tmp=tmp_path))
    assert "\n" not in str(error.value) and time.monotonic() - start < 15


def test_journal_files_and_rdb_urls_open():
    assert hpo_storage.open_storage(None) is None
    assert isinstance(hpo_storage.open_storage("sqlite:///:memory:"), optuna.storages.RDBStorage)


def test_journal_storage_names(tmp_path):
    for url in (f"journal:{tmp_path / 'a'}", str(tmp_path / "b.log"), str(tmp_path / "c.journal")):
        storage = hpo_storage.open_storage(url)
        assert isinstance(storage, optuna.storages.JournalStorage)
        assert hpo_storage.describe(storage).endswith(url.removeprefix("journal:"))


def study_summary(rows):
    """A study's bookkeeping: the counts, and the trials by state."""
    states = [row["state"] for row in rows]
    return {"trials": len(rows), "complete": states.count("COMPLETE"),
            "numbers_unique": len({row["number"] for row in rows}) == len(rows)}  # fmt: skip


@pytest.mark.slow
def test_two_concurrent_workers_share_one_journal_study(tmp_path):
    """Two worker commands started together on one journal file, 6 trials in batches of 2: the
    study ends with 6 finished trials, no point proposed twice, none lost, and the same
    bookkeeping as a one-worker study of 6 trials."""
    shared = ["--trials", "6", "--storage", "journal:shared.log"]
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(
            lambda i: run_module("tdpo_jax.hpo", *HPO, *shared, "--out-dir", f"w{i}", cwd=tmp_path),
            range(2),
        ))  # fmt: skip
    for run in runs:
        assert run.returncode == 0, run.stderr[-3000:]
    alone = run_module("tdpo_jax.hpo", *HPO, "--trials", "6", "--storage", "journal:alone.log",
                       "--out-dir", "alone", cwd=tmp_path)  # fmt: skip
    assert alone.returncode == 0, alone.stderr
    study = load(tmp_path / "shared.log")
    counted = [t for t in study.trials if not t.user_attrs.get("surplus")]
    assert [t.state.name for t in counted] == ["COMPLETE"] * 6
    points = [t.params["cg_damping"] for t in counted]
    assert len(set(points)) == 6  # nothing proposed twice
    assert sum(t.user_attrs.get("env_defaults", False) for t in counted) == 1  # enqueued once
    assert len({t.user_attrs["worker"] for t in counted}) <= 2
    # every worker's last write holds the whole study; the best is the study's best
    rows = [json.loads((tmp_path / f"w{i}" / "trials.json").read_text()) for i in range(2)]
    best = [json.loads((tmp_path / f"w{i}" / "best_trial.json").read_text()) for i in range(2)]
    last = max(range(2), key=lambda i: len(rows[i]))
    assert study_summary(rows[last]) == study_summary(
        json.loads((tmp_path / "alone" / "trials.json").read_text())
    )
    one = json.loads((tmp_path / "alone" / "best_trial.json").read_text())
    for key in ("finished_trials", "failed_trials", "interrupted_trials"):
        assert best[last][key] == one[key], key
    assert best[last]["best_value"] == max(t.value for t in counted)


@pytest.mark.slow
def test_a_worker_killed_mid_batch_leaves_a_sound_study_and_its_trials_are_asked_again(tmp_path):
    """Worker B is killed (SIGKILL) while its first batch trains; worker A, started then, runs
    the rest and, once B's heartbeat is 4 s old, B's trials again: 4 finished trials, B's
    two failed without a reason (not counted) and asked again with the same points."""
    shared = [*HPO, "--trials", "4", "--storage", "journal:s.log", "--stale-after", "4"]
    b = start_module("tdpo_jax.hpo", *shared, "--out-dir", "b", cwd=tmp_path)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:  # B's first batch is RUNNING (it compiles, then trains)
            if (tmp_path / "s.log").exists() and any(
                t.state.name == "RUNNING" and t.params for t in load(tmp_path / "s.log").trials
            ):
                break
            time.sleep(0.5)
        os.kill(b.pid, signal.SIGKILL)
    finally:
        b.wait()
    a = run_module("tdpo_jax.hpo", *shared, "--out-dir", "a", cwd=tmp_path)
    assert a.returncode == 0, a.stderr[-3000:]
    assert "re-queued trial(s) [0, 1]" in a.stdout
    study = load(tmp_path / "s.log")
    by_number = {t.number: t for t in study.trials}
    assert [by_number[n].state.name for n in (0, 1)] == ["FAIL", "FAIL"]
    assert counted_trials(study) == 4
    complete = [t for t in study.trials if t.state.name == "COMPLETE"]
    assert len(complete) == 4
    again = {
        t.user_attrs["requeued_from"]: t.params for t in complete if "requeued_from" in t.user_attrs
    }
    assert again == {0: by_number[0].params, 1: by_number[1].params}
