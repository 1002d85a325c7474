"""The HPO loop: lanes score what a plain fit + evaluate gives, static groups, resume, outputs."""

import dataclasses
import functools
import json
import shlex
import time

import jax
import numpy as np
import optuna
import pytest
import tyro
from support.cli import run_module
from support.settings import SMALL
from support.toy_envs import SmoothOscillator

from tdpo_jax import envs
from tdpo_jax.cli.train import train_args_class
from tdpo_jax.config import for_env
from tdpo_jax.evaluate import evaluate_policy
from tdpo_jax.hpo import Lanes, SearchSettings, counted_trials, open_study, run_search, scoring
from tdpo_jax.hpo.storage import HEARTBEAT_ATTR as LAST_HEARTBEAT
from tdpo_jax.scoring import env_metric
from tdpo_jax.train import fit


def settings(**changes):
    base = SearchSettings(
        env="smooth", env_options={}, iterations=2, seeds=1, objective="final", last_k=1,
        eval_episodes=3, eval_seed=0, eval_discount=None, fixed=SMALL,
        space=(), x64=False, trials=4, batch=4,
    )  # fmt: skip
    return dataclasses.replace(base, **changes)


def test_lane_scores_equal_a_plain_fit_then_evaluate(x64):
    """Lane (setting 1, seed 1) of a 2 × 2 batch: its score after iterations 2 and 3 is
    evaluate_policy of fit's policy after 2 and 3 iterations; best_last_k is their max."""
    env = SmoothOscillator(horizon=10, fixed_init=False)
    search = settings(iterations=3, seeds=2, objective="best_last_k", last_k=2)
    lanes = Lanes(env, search)
    config, base = for_env(env, **search.fixed)
    arrays = lanes.run(config, [{}, {"cg_damping": 0.5}], base)
    assert arrays["scores"].shape == (2, 2, 2)
    np.testing.assert_array_equal(arrays["seed_objectives"], arrays["scores"].max(-1))
    hparams = base._replace(cg_damping=0.5)
    state, _ = fit(config=config, env=env, hparams=hparams, key=jax.random.PRNGKey(1),
                   num_iterations=2, log=lambda _: None)  # fmt: skip
    expected = []
    for more in (0, 1):
        if more:
            state, _ = fit(config=config, env=env, hparams=hparams, key=jax.random.PRNGKey(1),
                           num_iterations=1, log=lambda _: None, state=state)  # fmt: skip
        stats = evaluate_policy(env, state.params, jax.random.PRNGKey(0), 3, 10, 0.95)
        expected.append(stats["normalized_discounted_payoff"])
    np.testing.assert_allclose(arrays["scores"][1, 1], expected, rtol=1e-9)
    assert not np.allclose(arrays["scores"][0, 1], arrays["scores"][1, 1])  # λ matters


class ScoredAtOtherDiscount(SmoothOscillator):
    """Trains at γ = 0.95 and is scored at 0.99, as the stand-up pendulums."""

    @property
    def tdpo_defaults(self) -> dict:
        return {**super().tdpo_defaults, "payoff_discount": 0.99}


def test_the_objective_scores_at_the_env_metric_not_the_training_discount(x64):
    # `pendulum` trains at 0.95; evaluate and compare score it at Table 3's 0.99, and so must
    # the search (it scored at the training discount once).
    pendulum = envs.make("pendulum")
    assert for_env(pendulum)[1].discount == 0.95
    assert scoring(pendulum, settings(env="pendulum")).discount == env_metric(pendulum)[1] == 0.99
    assert scoring(pendulum, settings(env="pendulum", eval_discount=0.9)).discount == 0.9
    # A lane's score is evaluate's at the env's metric, not at the γ the lane trains with.
    env = ScoredAtOtherDiscount(horizon=10, fixed_init=False)
    config, base = for_env(env, **SMALL)
    arrays = Lanes(env, settings()).run(config, [{}], base)
    state, _ = fit(config=config, env=env, hparams=base, key=jax.random.PRNGKey(0),
                   num_iterations=2, log=lambda _: None)  # fmt: skip
    at = {
        discount: evaluate_policy(env, state.params, jax.random.PRNGKey(0), 3, 10, discount)
        for discount in (0.99, 0.95)
    }
    np.testing.assert_allclose(
        arrays["scores"][0, 0, -1], at[0.99]["normalized_discounted_payoff"], rtol=1e-9
    )
    assert not np.isclose(
        at[0.99]["normalized_discounted_payoff"], at[0.95]["normalized_discounted_payoff"]
    )


def test_search_groups_static_values_resumes_and_writes_a_train_config(tmp_path):
    env = SmoothOscillator(horizon=12, fixed_init=False)
    storage = f"sqlite:///{tmp_path / 'hpo.db'}"
    fixed = {k: v for k, v in SMALL.items() if k != "window"}  # searched: 10 (the default) or 2
    search = settings(
        fixed=fixed, space=("window=2,10", "cg_damping=0:4"), out_dir=tmp_path / "out"
    )
    lines = []
    summary = run_search(env, search, storage, "s", log=lines.append)
    trials = json.loads((tmp_path / "out" / "trials.json").read_text())
    assert [t["state"] for t in trials] == ["COMPLETE"] * 4
    assert trials[0]["env_defaults"] and trials[0]["settings"]["window"] == 10  # the reference's
    windows = {t["settings"]["window"] for t in trials}
    progress = [line for line in lines if line.startswith("trials ")]
    assert len(progress) == 1 and f"| {len(windows)} group(s) |" in progress[0]
    assert summary["best_value"] == max(t["value"] for t in trials)
    best = json.loads((tmp_path / "out" / "best_config.json").read_text())
    assert set(best) == {"env", "env_options", "seed", "config", "hparams", "x64"}
    config, hparams = for_env(env, **{**fixed, **summary["best_settings"]})
    assert best["hparams"] == hparams._asdict()
    assert best["config"]["window"] == config.window
    # the printed command gives train the same settings
    argv = shlex.split(summary["train_command"])[3:]
    args = tyro.cli(train_args_class(), args=argv)
    flags = {f.name: getattr(args, f.name) for f in dataclasses.fields(args)}
    overrides = {k: v for k, v in flags.items() if k in {**best["config"], **best["hparams"]}}
    overrides = {k: v for k, v in overrides.items() if v is not None}
    assert for_env(env, **overrides) == (config, hparams)
    assert (tmp_path / "out" / "hpo_progress.png").stat().st_size > 0

    resumed = run_search(env, dataclasses.replace(search, trials=6, batch=2), storage, "s",
                         log=lambda _: None)  # fmt: skip
    again = json.loads((tmp_path / "out" / "trials.json").read_text())
    assert resumed["finished_trials"] == 6
    assert [t["value"] for t in again[:4]] == [t["value"] for t in trials]
    with pytest.raises(ValueError, match=r"other settings .*'iterations': \(2, 3\)"):
        run_search(env, dataclasses.replace(search, iterations=3, trials=7), storage, "s")


def test_interrupted_trial_is_failed_and_asked_again(tmp_path):
    storage = f"sqlite:///{tmp_path / 'hpo.db'}"
    study, requeued = open_study(storage, "cut", settings())
    assert requeued == []
    cut = study.ask()
    cut.suggest_float("cg_damping", 0.1, 1.0, log=True)  # a search that died mid-batch
    study, requeued = open_study(storage, "cut", settings(trials=9))  # trials may change
    assert requeued == []  # its heartbeat is fresh: another worker may be running it
    cut.set_user_attr(LAST_HEARTBEAT, time.time() - 121)  # no sign of life for > 120 s
    study, requeued = open_study(storage, "cut", settings(trials=9))
    assert requeued == [0]
    trials = study.get_trials()
    assert trials[0].state == optuna.trial.TrialState.FAIL
    assert trials[1].state == optuna.trial.TrialState.WAITING
    assert trials[1].system_attrs["fixed_params"] == trials[0].params
    assert counted_trials(study) == 0  # a cut-off trial does not count towards --trials


hpo_cli = functools.partial(run_module, "tdpo_jax.hpo")


def test_cli_runs_a_tiny_search_and_rejects_bad_input(tmp_path):
    tiny = ["--env", "pendulum", "--iterations", "1", "--seeds", "1", "--eval-episodes", "2",
            "--set", "horizon=10", "num_pairs=2", "line_search_states=1", "window=1"]  # fmt: skip
    result = hpo_cli(*tiny, "--space", "nope=1:2", cwd=tmp_path)
    assert result.returncode == 2 and "cannot search 'nope'" in result.stderr
    result = hpo_cli(*tiny, "--storage", "hpo.db", cwd=tmp_path)
    assert result.returncode == 2 and "sqlite:///hpo.db" in result.stderr
    result = hpo_cli(*tiny, "--trials", "2", "--batch", "2", "--study", "sqlite:///db/h.db",
                     "--out-dir", "out", "--space", "cg_damping=0:1", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "trials 0-1 | 1 group(s)" in result.stdout
    assert "python -m tdpo_jax.train --env pendulum --iterations 1 --cg-damping" in result.stdout
    assert (tmp_path / "db" / "h.db").is_file()
    assert json.loads((tmp_path / "out" / "best_config.json").read_text())["env"] == "pendulum"


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"trials": 0}, r"counts must be ≥ 1, got \{'trials': 0\}"),
        ({"objective": "mean"}, "objective 'mean'; valid: 'final', 'best_last_k'"),
        ({"objective": "best_last_k", "last_k": 3}, "last_k=3 must be in 1 … iterations=2"),
        ({"last_k": 2}, "last_k applies to objective 'best_last_k' only"),
        ({"eval_discount": 1.0}, "valid: 0 < γ < 1"),
    ],
)
def test_bad_search_settings_are_clear_errors(changes, message):
    with pytest.raises(ValueError, match=message):
        settings(**changes).check()
