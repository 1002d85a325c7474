"""`python -m tdpo_jax.evaluate`: the payoff it reports, its JSON and plot, and its input errors."""

import json

import jax
import numpy as np
import pytest

from tdpo_jax import envs
from tdpo_jax.cli.evaluate import main
from tdpo_jax.evaluate import evaluate_policy
from tdpo_jax.policy import apply_policy, init_policy, save_policy


def policy_file(tmp_path, env, seed=0):
    # a larger output layer than the reference's 1e-3 gain, so the policy actually acts
    params = init_policy(jax.random.PRNGKey(seed), env.observation_size, env.action_size, (8,))
    params["fc2_mu"]["weight"] = params["fc2_mu"]["weight"] * 300.0
    path = tmp_path / "policy.npz"
    save_policy(path, params)
    return path, params


def hand_payoffs(env, params, key, episodes, horizon, discount):
    """Per-episode (normalised discounted payoff, return) by a plain Python loop of env.step."""
    payoffs, returns = [], []
    step = jax.jit(lambda s: env.step(s, apply_policy(params, s.obs)))
    for k in jax.random.split(key, episodes):
        state, disc, total = env.reset(k), 0.0, 0.0
        for t in range(horizon):
            state = step(state)
            disc += discount**t * float(state.reward)
            total += float(state.reward)
        payoffs.append((1 - discount) / (1 - discount**horizon) * disc)
        returns.append(total)
    return np.array(payoffs), np.array(returns)


def test_payoff_and_spread_match_a_hand_rollout(x64):
    env = envs.make("pendulum")
    params = init_policy(jax.random.PRNGKey(1), 3, 1, (8,))
    params["fc2_mu"]["weight"] = params["fc2_mu"]["weight"] * 300.0
    key, horizon, discount = jax.random.PRNGKey(7), 50, 0.97
    stats = evaluate_policy(env, params, key, 3, horizon, discount)
    payoffs, returns = hand_payoffs(env, params, key, 3, horizon, discount)
    assert np.ptp(payoffs) > 1e-3  # different initial states: the spread is not vacuous
    assert stats["normalized_discounted_payoff"] == pytest.approx(payoffs.mean(), rel=1e-10)
    assert stats["normalized_discounted_payoff_std"] == pytest.approx(payoffs.std(), rel=1e-8)
    assert stats["normalized_discounted_payoff_min"] == pytest.approx(payoffs.min(), rel=1e-10)
    assert stats["normalized_discounted_payoff_max"] == pytest.approx(payoffs.max(), rel=1e-10)
    assert stats["normalized_discounted_payoff_median"] == pytest.approx(
        np.median(payoffs), rel=1e-10
    )
    assert stats["undiscounted_return_median"] == pytest.approx(np.median(returns), rel=1e-10)
    assert stats["undiscounted_return"] == pytest.approx(returns.mean(), rel=1e-10)
    assert stats["episodes"] == 3


def test_cli_writes_json_and_plot_and_the_seed_fixes_the_states(tmp_path, capsys):
    env = envs.make("pendulum")
    path, _ = policy_file(tmp_path, env)
    common = ["--env", "pendulum", "--policy", str(path), "--episodes", "4"]
    main([*common, "--seed", "3", "--json", str(tmp_path / "a.json"), "--plot",
          str(tmp_path / "a.png")])  # fmt: skip
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((tmp_path / "a.json").read_text())
    assert printed == written
    assert {"normalized_discounted_payoff", "undiscounted_return", "episodes"} <= set(written)
    # the env's own metric: Table 3's γ 0.99, not the training discount 0.95
    assert written["episodes"] == 4 and written["discount"] == env.tdpo_defaults["payoff_discount"]
    assert (tmp_path / "a.png").stat().st_size > 10_000
    main([*common, "--seed", "3"])
    assert json.loads(capsys.readouterr().out) == printed  # same seed, same initial states
    main([*common, "--seed", "4"])
    other = json.loads(capsys.readouterr().out)
    assert other["normalized_discounted_payoff"] != printed["normalized_discounted_payoff"]


@pytest.mark.parametrize(
    "change, message",
    [
        ({"--policy": "missing.npz"}, "does not exist"),
        ({"--env": "nope"}, "unknown environment 'nope'"),
        ({"--env": "leg_100hz"}, "observation size 4"),  # a 3 → 1 policy on the 4 → 2 leg
        ({"--episodes": "0"}, "--episodes must be ≥ 1, got 0"),
    ],
)
def test_bad_input_exits_2_with_an_error_line(tmp_path, capsys, change, message):
    path, _ = policy_file(tmp_path, envs.make("pendulum"))
    args = {"--env": "pendulum", "--policy": str(path), "--episodes": "2", **change}
    if change.get("--policy") == "missing.npz":
        args["--policy"] = str(tmp_path / "missing.npz")
    with pytest.raises(SystemExit) as exit_info:
        main([item for pair in args.items() for item in pair])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err


@pytest.mark.slow
def test_leg_100hz_two_episodes_with_the_leg_plot(tmp_path, capsys):
    env = envs.make("leg_100hz")
    path, _ = policy_file(tmp_path, env)
    main(["--env", "leg_100hz", "--policy", str(path), "--episodes", "2",
          "--plot", str(tmp_path / "leg.png")])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["horizon"] == 200 and out["discount"] == pytest.approx(0.99)
    # every step's reward lies in [−100, 0] unless the torque-smoothness term is huge; the
    # payoff is a weighted mean of rewards, so it is finite and non-positive
    assert np.isfinite(out["normalized_discounted_payoff"])
    assert out["normalized_discounted_payoff"] <= 0.0
    assert (tmp_path / "leg.png").stat().st_size > 20_000


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # inf − inf
def test_a_simulation_that_diverges_is_an_error_not_a_score(tmp_path, monkeypatch, capsys):
    from support.toy_envs import Unstable

    monkeypatch.setattr(envs, "make", lambda name, **options: Unstable())
    path, _ = policy_file(tmp_path, Unstable())
    out = tmp_path / "scores.json"
    with pytest.raises(SystemExit) as stop:
        main(["--env", "unstable", "--policy", str(path), "--episodes", "4", "--json", str(out)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 3 and len(lines) == 1
    assert lines[0].startswith("error: the score is not finite") and "diverged" in lines[0]
    assert not out.exists()  # no NaN in a JSON file


def test_a_runs_checkpoint_is_evaluated_as_its_policy(tmp_path, capsys):
    from support.settings import checkpointed_pendulum_run

    from tdpo_jax.policy import load_policy
    from tdpo_jax.rundir.checkpoint import checkpoint_policy

    run = tmp_path / "run"
    checkpointed_pendulum_run(run, 2)
    final = load_policy(run / "policy.npz")
    assert jax.tree.all(
        jax.tree.map(np.array_equal, checkpoint_policy(run / "checkpoint" / "2"), final)
    )
    first = checkpoint_policy(run / "checkpoint" / "1", dtype=jax.numpy.bfloat16)
    assert jax.tree.structure(first) == jax.tree.structure(final)
    assert all(leaf.dtype == jax.numpy.bfloat16 for leaf in jax.tree.leaves(first))

    capsys.readouterr()
    scores = {}
    for name, policy in (("npz", run / "policy.npz"), ("checkpoint", run / "checkpoint" / "2")):
        main(["--env", "pendulum", "--policy", str(policy), "--episodes", "3"])
        scores[name] = json.loads(capsys.readouterr().out)
        del scores[name]["policy"]
    assert scores["checkpoint"] == scores["npz"]
    from tdpo_jax.cli import render as render_cli

    drawn = {}
    for name, policy in (("npz", run / "policy.npz"), ("checkpoint", run / "checkpoint" / "2")):
        strip = tmp_path / f"{name}.png"
        render_cli.main(["--env", "pendulum", "--policy", str(policy), "--duration", "1",
                         "--strip", str(strip)])  # fmt: skip
        drawn[name] = json.loads(capsys.readouterr().out)
        del drawn[name]["policy"], drawn[name]["strip"]
    assert drawn["checkpoint"] == drawn["npz"]

    for policy, more, message in [
        (
            run / "checkpoint",
            [],
            "is no checkpoint of a run (expected <run>/checkpoint/<iteration>",
        ),
        (run, [], f"the run's checkpoints: 1, 2 (e.g. {run / 'checkpoint' / '2'})"),
        (run / "checkpoint" / "2", ["--policy-kind", "transformed"], "its policy kind is 'mlp'"),
    ]:
        with pytest.raises(SystemExit) as stop:
            main(["--env", "pendulum", "--policy", str(policy), "--episodes", "2", *more])
        err = capsys.readouterr().err
        assert stop.value.code == 2 and err.startswith("error: ") and message in err, err
