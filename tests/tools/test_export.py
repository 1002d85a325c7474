"""Exported policies run outside Python (gcc, onnxruntime) and give apply_policy's actions."""

import functools
import json
import re
import tempfile

import jax
import numpy as np
import pytest
from support import REFERENCE_AGENTS
from support.cli import run_module

from tdpo_jax.export.c import ordered_layers, write_c
from tdpo_jax.export.check import (
    TOLERANCE,
    check_export,
    compare,
    compile_harness,
    random_observations,
    reference_actions,
    run_c,
)
from tdpo_jax.export.onnx import write_onnx
from tdpo_jax.policy import init_policy, load_policy, save_policy

AGENTS = sorted(REFERENCE_AGENTS.glob("*.npz"))


def trained_layout_policy(tmp_path, obs_size, action_size, hidden):
    """A policy of other sizes, saved and loaded as `train` writes policy.npz."""
    params = init_policy(jax.random.PRNGKey(3), obs_size, action_size, hidden)
    # the output gain 1e-3 makes μ ≈ 0; scale it up so the check sees real actions
    output = ordered_layers(params)[-1]
    params[output]["weight"] = params[output]["weight"] * 1e3
    save_policy(tmp_path / "policy.npz", params)
    return load_policy(tmp_path / "policy.npz")


@pytest.mark.parametrize("agent", AGENTS, ids=lambda p: p.stem)
def test_c_export_of_the_reference_agents_matches_apply_policy(agent, tmp_path):
    assert len(AGENTS) == 2
    params = load_policy(agent)
    paths = write_c(params, tmp_path)
    assert [p.name for p in paths] == ["tdpo_policy.h", "tdpo_policy.c"]
    result = check_export(params, "c", paths, samples=2000)
    assert result["within_tolerance"], result
    assert result["max_rel_error"] <= TOLERANCE


@pytest.mark.parametrize("hidden", [(7, 5, 3), (16,)])
def test_c_export_of_other_shapes_and_names(hidden, tmp_path):
    params = trained_layout_policy(tmp_path, 3, 2, hidden)
    paths = write_c(params, tmp_path / "c", name="leg_policy")
    header = paths[0].read_text()
    assert "#define LEG_POLICY_OBS_SIZE 3" in header
    assert "void leg_policy(const float *obs, float *action);" in header
    source = paths[1].read_text()
    assert "malloc" not in source and "#include <math.h>" in source
    result = check_export(params, "c", paths, samples=500)
    assert result["within_tolerance"], result


def test_c_arrays_hold_exactly_the_float32_weights(tmp_path):
    params = load_policy(AGENTS[0])
    source = write_c(params, tmp_path)[1].read_text()
    printed = {}
    for name, body in re.findall(r"static const float (\w+)\[[^=]*= \{(.*?)\};", source, re.S):
        printed[name] = np.array(re.findall(r"(-?[0-9.e+-]+)f", body), np.float32)
    for layer, tensors in params.items():
        for kind, value in tensors.items():
            expected = np.asarray(value, np.float32).ravel()
            np.testing.assert_array_equal(printed[f"{layer}_{kind}"], expected)


def test_check_catches_a_wrong_export(tmp_path):
    """The comparison can fail: one weight changed in the C source is caught."""
    params = load_policy(AGENTS[0])
    paths = write_c(params, tmp_path)
    source = paths[1].read_text()
    first = re.search(
        r"static const float fc2_weight\[64\]\[64\] = \{\n    \{(-?[0-9.e+-]+)f", source
    )
    paths[1].write_text(source.replace(first.group(1), str(float(first.group(1)) + 0.5), 1))
    obs = random_observations(4, 500)
    with tempfile.TemporaryDirectory() as build:
        actual = run_c(compile_harness(tmp_path, "tdpo_policy", build), obs, 2)
    result = compare(actual, reference_actions(params, obs))
    assert not result["within_tolerance"] and result["max_rel_error"] > 1e-4


@pytest.mark.parametrize("which", ["reference", "other"])
def test_onnx_export_matches_apply_policy_in_onnxruntime(which, tmp_path):
    if which == "reference":
        params = load_policy(AGENTS[-1])
    else:
        params = trained_layout_policy(tmp_path, 5, 3, (9, 4))
    paths = write_onnx(params, tmp_path)
    assert [p.name for p in paths] == ["tdpo_policy.onnx"]
    result = check_export(params, "onnx", paths, samples=1000)
    assert result["within_tolerance"], result


export_cli = functools.partial(run_module, "tdpo_jax.export")


def test_cli_exports_checks_benchmarks_and_rejects_bad_input(tmp_path):
    agent = str(AGENTS[0])
    result = export_cli("--policy", agent, "--format", "c", "--out", "c", "--bench",
                        "--json", "c/result.json", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "(4 → 64 → 64 → 2)" in result.stdout and "(ok, tolerance 1e-05)" in result.stdout
    report = json.loads((tmp_path / "c" / "result.json").read_text())
    assert report["check"]["within_tolerance"] and report["bench"]["cpu_ns_per_call_median"] > 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == [
        "result.json", "tdpo_policy.c", "tdpo_policy.h",
    ]  # fmt: skip
    result = export_cli("--policy", agent, "--format", "onnx", "--out", "o", "--bench",
                        cwd=tmp_path)  # fmt: skip
    assert result.returncode == 2 and "--bench times the C export" in result.stderr
    result = export_cli("--policy", agent, "--format", "c", "--out", "x", "--name", "a-b",
                        cwd=tmp_path)  # fmt: skip
    assert result.returncode == 2 and "'a-b' is not a C identifier" in result.stderr
    result = export_cli("--policy", "missing.npz", "--format", "c", "--out", "x", cwd=tmp_path)
    assert result.returncode == 2 and "does not exist" in result.stderr
