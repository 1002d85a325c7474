"""The HPO search space: parsing, clear errors, and the paper's transforms (C.10.3) as sampled."""

import numpy as np
import optuna
import pytest
from support.toy_envs import SmoothOscillator

from tdpo_jax import envs
from tdpo_jax.config import for_env
from tdpo_jax.hpo.space import (
    Dimension,
    check_space,
    default_space,
    from_search,
    parse_dimension,
    search_params,
    suggest,
    to_search,
)


def test_parse_picks_the_papers_transform_per_setting():
    discount = parse_dimension("discount=0.9:0.999")
    assert (discount.kind, discount.key) == ("horizon", "1/(1-discount)")
    damping = parse_dimension("cg_damping=0:1")  # 0 reachable: log(c + 1e-5)
    assert (damping.kind, damping.key) == ("log_offset", "cg_damping+1e-05")
    assert parse_dimension("wasserstein_coef=0.1:10").kind == "log"
    pairs = parse_dimension("num_pairs=8:64")
    assert (pairs.kind, pairs.low, pairs.high, pairs.static) == ("int_log", 8, 64, True)
    widths = parse_dimension("hidden_sizes=64x64,32")
    assert widths.choices == ("64x64", "32") and widths.static
    assert parse_dimension("use_sensitivity=true,False").choices == (True, False)
    assert not parse_dimension("explorer_lr=0.001,0.01").static


@pytest.mark.parametrize(
    "spec, message",
    [
        ("nope=1:2", "cannot search 'nope'; searchable settings are num_pairs"),
        ("horizon=10:20", "horizon is the episode length"),
        ("cg_damping=1:0.1", "need LOW < HIGH"),
        ("cg_damping=-1:1", "LOW ≥ 0"),
        ("discount=0.5:1.0", "inside (0, 1)"),
        ("num_pairs=0.5:8", "integers ≥ 1"),
        ("perturbation=1:2", "not numeric"),
        ("window=3", "two or more distinct values"),
        ("line_search=yes,no", "not true or false"),
        ("hidden_sizes=64-64,32", "widths joined by 'x'"),
        ("cg_damping", "is not NAME=LOW:HIGH"),
    ],
)
def test_bad_dimension_is_a_clear_error(spec, message):
    with pytest.raises(ValueError, match="--space") as error:
        parse_dimension(spec)
    assert message in str(error.value)


def test_check_space_rejects_invalid_values_and_overlaps():
    env = envs.make("pendulum")  # horizon 200
    with pytest.raises(ValueError, match="invalid perturbation='bogus'"):
        check_space([parse_dimension("perturbation=reference,bogus")], env, {})
    with pytest.raises(ValueError, match="window"):
        check_space([parse_dimension("window=1,500")], env, {})
    with pytest.raises(ValueError, match="searched twice"):
        check_space([parse_dimension("cg_damping=0:1")] * 2, env, {})
    with pytest.raises(ValueError, match=r"both searched \(--space\) and fixed"):
        check_space([parse_dimension("cg_damping=0:1")], env, {"cg_damping": 0.1})
    check_space([parse_dimension("window=1,5"), parse_dimension("discount=0.9:0.99")], env, {})


def test_transforms_invert_and_fixed_trials_decode():
    dims = [
        parse_dimension("discount=0.9:0.999"),
        parse_dimension("cg_damping=0:1"),
        parse_dimension("num_pairs=8:64"),
        parse_dimension("hidden_sizes=64x64,32x32"),
    ]
    for dim, value in zip(dims[:2], (0.99, 0.25), strict=True):
        assert from_search(dim, to_search(dim, value)) == pytest.approx(value, rel=1e-12)
    trial = optuna.trial.FixedTrial(
        {
            "1/(1-discount)": 100.0,
            "cg_damping+1e-05": 1e-5,
            "num_pairs": 16,
            "hidden_sizes": "32x32",
        }
    )
    values = suggest(trial, dims)
    assert values.pop("hidden_sizes") == (32, 32)
    assert values == pytest.approx({"discount": 0.99, "cg_damping": 0.0, "num_pairs": 16})
    values["hidden_sizes"] = (32, 32)
    params = search_params(dims, values)
    assert params["1/(1-discount)"] == pytest.approx(100.0)
    assert params["hidden_sizes"] == "32x32"
    assert search_params(dims, {**values, "num_pairs": 128}) is None  # outside the domain


def test_samples_are_log_uniform_in_the_horizon_and_in_c_plus_offset():
    """C.10.3 as sampled: log(1/(1−γ)) uniform over [log 10, log 1000], log(c + 1e-5) uniform."""
    dims = [parse_dimension("discount=0.9:0.999"), parse_dimension("cg_damping=0:1")]
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    samples = []
    for _ in range(800):
        trial = study.ask()
        samples.append(suggest(trial, dims))
        study.tell(trial, 0.0)
    horizons = np.array([1.0 / (1.0 - s["discount"]) for s in samples])
    damping = np.array([s["cg_damping"] for s in samples])
    assert 70 < np.median(horizons) < 140  # log-uniform: 100; γ uniform would give ≈ 20
    assert horizons.min() >= 10 - 1e-9 and horizons.max() <= 1000 + 1e-6
    # P(c < 1e-3) = log(101) / log(100001) ≈ 0.40 (uniform c: 0.001)
    assert 0.33 < np.mean(damping < 1e-3) < 0.47
    assert damping.min() >= 0.0


def test_default_space_spans_a_decade_around_the_env_and_skips_fixed():
    _, base = for_env(envs.make("pendulum_nlr_v1"))
    dims = {dim.name: dim for dim in default_space(base, {"explorer_lr": 0.02})}
    assert "explorer_lr" not in dims
    assert dims["discount"] == Dimension("discount", "horizon", pytest.approx(0.9), 0.999)
    assert dims["cg_damping"].low == pytest.approx(0.001)
    assert dims["cg_damping"].high == pytest.approx(0.1)
    # a short-horizon env: the discount's lower end stops at γ = 0.5 (horizon 2)
    _, short = for_env(SmoothOscillator(), discount=0.9)
    assert default_space(short, {})[0].low == pytest.approx(0.5)
