"""Every bad input ends in one clear line: the table of cases across train, sweep, bench,
evaluate and the Python API. Each command case must exit non-zero with exactly one `error:` line
on stderr that names the bad value (the expected text), and no traceback; each API case must
raise ValueError (or OSError for paths) with the expected text. Nothing here trains."""

import dataclasses
import io
import json
import math
import os
import zipfile

import jax
import numpy as np
import pytest

from tdpo_jax import envs
from tdpo_jax.cli import bench, compare, evaluate, export, hpo, render, sweep, train
from tdpo_jax.config import HParams, for_env, validate_hparams
from tdpo_jax.policy import init_policy, load_policy, save_policy
from tdpo_jax.rundir.directory import default_run_dir
from tdpo_jax.sweep import run_sweep
from tdpo_jax.train import fit, make_train
from tdpo_jax.train.run import RunOptions

COMMANDS = {"train": train.main, "sweep": sweep.main, "bench": bench.main,
            "evaluate": evaluate.main, "render": render.main, "compare": compare.main,
            "hpo": hpo.main, "export": export.main}  # fmt: skip
EVAL = ["--env", "pendulum", "--policy"]
RENDER = ["--env", "pendulum", "--policy", "{good}", "--out", "{scratch}/p.gif"]
COMPARE = ["--env", "pendulum", "--out", "{scratch}/compare"]
HPO = ["--env", "pendulum", "--out-dir", "{scratch}/hpo"]
EXPORT = ["--policy", "{good}", "--format", "c", "--out", "{scratch}/export"]
EXPORT_ANY = ["--policy", "{good}", "--out", "{scratch}/export"]  # --format given by the case
SMALL_RUN = ["--num-pairs", "4", "--line-search-states", "2"]

# (command, arguments, text the one error line must contain). {name} is a file from `inputs`.
CASES = [
    ("train", ["--env", "nope"], "unknown environment 'nope'"),
    ("train", ["--env", "pendulum", "--discount", "1.5"], "invalid discount=1.5; valid: 0 <"),
    ("train", ["--env", "pendulum", "--cg-damping", "inf"], "invalid cg_damping=inf"),
    ("train", ["--env", "pendulum", "--cg-damping", "nan"], "invalid cg_damping=nan"),
    ("train", ["--env", "pendulum", "--cg-damping", "-1"], "invalid cg_damping=-1.0; valid: a"),
    (
        "train",
        ["--env", "pendulum", "--init-exploration-std", "inf"],
        "invalid init_exploration_std=inf",
    ),
    (
        "train",
        ["--env", "pendulum", "--init-exploration-std", "0"],
        "invalid init_exploration_std=0.0; valid: a finite number > 0",
    ),
    (
        "train",
        ["--env", "pendulum", "--init-exploration-std", "-1"],
        "invalid init_exploration_std=-1.0",
    ),
    (
        "train",
        ["--env", "pendulum", "--init-exploration-std", "nan"],
        "invalid init_exploration_std=nan",
    ),
    ("train", ["--env", "pendulum", "--explorer-lr", "inf"], "invalid explorer_lr=inf"),
    ("train", ["--env", "pendulum", "--explorer-lr", "nan"], "invalid explorer_lr=nan"),
    ("train", ["--env", "pendulum", "--trust-region-radius", "-5"], "invalid trust_region_radius"),
    ("train", ["--env", "pendulum", "--window", "0"], "invalid window=0; valid: 1 ≤ window"),
    ("train", ["--env", "pendulum", "--num-pairs", "0"], "invalid num_pairs=0"),
    ("train", ["--env", "pendulum", "--branches-per-base", "3"], "invalid branches_per_base=3"),
    ("train", ["--env", "pendulum", "--hidden-sizes", "0"], "invalid hidden_sizes=(0,)"),
    ("train", ["--env", "pendulum", "--iterations", "0"], "--iterations 0 must be ≥ 1"),
    ("train", ["--env", "pendulum", "--iterations", "abc"], "Error parsing --iterations"),
    ("train", ["--env", "pendulum", "--num-timesteps", "0"], "--num-timesteps 0 must be ≥ 1"),
    ("train", ["--env", "pendulum", "--iterations", "5", "--num-timesteps", "9"], "not both"),
    ("train", ["--env", "pendulum", "--chunk", "0"], "chunk_size=0 (--chunk); valid: an integer"),
    ("train", ["--env", "pendulum", "--chunk-seconds", "0"], "chunk_seconds=0.0 (--chunk-seconds)"),
    ("train", ["--env", "pendulum", "--keep-checkpoints", "0"], "invalid keep_checkpoints=0"),
    ("train", ["--env", "pendulum", "--checkpoint-every", "0"], "invalid checkpoint_every=0"),
    ("train", ["--env", "pendulum", "--checkpoint-every-s", "-1"], "checkpoint_every_s=-1.0"),
    ("train", ["--env", "pendulum", "--max-rejections", "0"], "max_consecutive_rejections=0"),
    ("train", ["--env", "pendulum", "--log", "tensorbord"], "unknown target(s) ['tensorbord']"),
    ("train", ["--env", "pendulum", "--env-option", "dt=-0.05"], "env pendulum: invalid dt=-0.05"),
    ("train", ["--env", "pendulum", "--env-option", "dt=abc"], "invalid dt='abc'"),
    ("train", ["--env", "pendulum", "--env-option", "dt=inf"], "invalid dt=inf"),
    (
        "train",
        ["--env", "pendulum", "--env-option", "episode_length=2.5"],
        "invalid episode_length=2.5; valid: an integer",
    ),
    ("train", ["--env", "pendulum", "--env-option", "nosuch=3"], "unknown option(s) ['nosuch']"),
    ("train", ["--env", "pendulum", "--env-option", "dt"], "--env-option 'dt' is not KEY=VALUE"),
    ("train", ["--env", "pendulum_nlr_v1", "--env-option", "T_des=0"], "invalid T_des=0"),
    ("train", ["--env", "pendulum", "--run-dir", "{nonempty}"], "is not empty"),
    ("train", ["--env", "pendulum", "--run-dir", "{a_file}"], "is a file, not a directory"),
    ("train", ["--env", "pendulum", "--run-dir", "{a_file}/sub"], "is a file, not a directory"),
    ("train", ["--env", "pendulum", "--run-dir", "{nonempty}", "--overwrite"], "also holds"),
    ("train", [], "--env NAME is required (or --resume RUN_DIR, or --config FILE)"),
    ("train", ["--resume", "{nonempty}/nothing"], "no run there (no config.json)"),
    ("train", ["--resume", "{bad_json_run}"], "is not valid JSON"),
    (
        "train",
        ["--resume", "{run}", "--cg-damping", "0.5"],
        "cg_damping: the run has 0.01, this command gives 0.5",
    ),
    ("train", ["--resume", "{run}", "--env", "pendulum_5x"], "env: the run has 'pendulum'"),
    ("train", ["--resume", "{run}", "--run-dir", "x"], "drop --run-dir"),
    ("train", ["--resume", "{run}", "--iterations", "0"], "--iterations 0 must be ≥ 1"),
    ("train", ["--env", "pendulum", "--allow-config-change"], "goes with --resume"),
    ("train", ["--env", "pendulum", "--bogus-flag", "1"], "Unrecognized options: --bogus-flag"),
    (
        "sweep",
        ["--env", "pendulum", "--grid", "discount=0.99,1.5"],
        "--grid {'discount': 1.5}: invalid discount=1.5",
    ),
    ("sweep", ["--env", "pendulum", "--grid", "cg_damping=-1"], "invalid cg_damping=-1.0"),
    ("sweep", ["--env", "pendulum", "--grid", "cg_damping=nan"], "invalid cg_damping=nan"),
    (
        "sweep",
        ["--env", "pendulum", "--grid", "init_exploration_std=0.1,-1"],
        "invalid init_exploration_std=-1.0",
    ),
    ("sweep", ["--env", "pendulum", "--grid", "horizon=10"], "cannot sweep ['horizon']"),
    ("sweep", ["--env", "pendulum", "--grid", "cg_damping=a,b"], "every value must be a number"),
    ("sweep", ["--env", "pendulum", "--grid", "cg_damping"], "is not NAME=V1,V2"),
    ("sweep", ["--env", "pendulum", "--seeds", "0"], "--seeds 0"),
    ("sweep", ["--env", "pendulum", "--json", "{nonempty}"], "--json"),
    ("sweep", ["--env", "pendulum", "--json", "{a_file}/out.json"], "--json"),
    ("sweep", ["--env", "pendulum", "--set", "num_pairs=0"], "invalid num_pairs=0"),
    ("sweep", ["--env", "pendulum", "--set", "bogus=1"], "unknown TDPO setting(s) ['bogus']"),
    ("sweep", ["--env", "nope"], "unknown environment 'nope'"),
    ("bench", ["--envs", "nope", "--lanes", "0"], "unknown env(s) ['nope']"),
    ("bench", ["--envs", "pendulum", "--solvers", "fast"], "takes default, mjx, fused, got"),
    ("bench", ["--envs", "pendulum", "--sections", "x"], "--sections takes raw"),
    ("bench", ["--envs", "pendulum", "--env-option", "dt=-1"], "env pendulum: invalid dt=-1"),
    ("bench", ["--envs", "pendulum", "--horizon", "0"], "invalid horizon=0"),
    ("bench", ["--envs", "pendulum", "--repeats", "0"], "'repeats': 0"),
    ("bench", ["--envs", "pendulum", "--json", "{nonempty}"], "--json"),
    ("evaluate", [*EVAL, "{nonempty}/missing.npz"], "does not exist"),
    ("evaluate", [*EVAL, "{truncated}"], "is not a readable policy .npz"),
    ("evaluate", [*EVAL, "{text}"], "is not a readable policy .npz"),
    ("evaluate", [*EVAL, "{npy}"], "a single array (.npy)"),
    ("evaluate", [*EVAL, "{bias_shape}"], "fc1.bias (3,) do not match"),
    ("evaluate", [*EVAL, "{no_bias}"], "layer fc2_mu has no bias"),
    ("evaluate", [*EVAL, "{chain}"], "fc2_mu.weight takes 5 inputs but the previous layer gives 8"),
    ("evaluate", [*EVAL, "{nan_policy}"], "is not finite: fc1.weight holds NaN"),
    ("evaluate", [*EVAL, "{no_output}"], "expected ['fc1', 'fc2_mu']"),
    ("evaluate", [*EVAL, "{bad_key}"], "unexpected key 'actor.weight'"),
    ("evaluate", [*EVAL, "{int_policy}"], "expected floats"),
    ("evaluate", ["--env", "leg_100hz", "--policy", "{good}"], "observation size 4"),
    ("evaluate", [*EVAL, "{good}", "--episodes", "0"], "--episodes must be ≥ 1, got 0"),
    ("evaluate", [*EVAL, "{good}", "--discount", "1.5"], "0 < discount ≤ 1"),
    ("evaluate", [*EVAL, "{good}", "--json", "{nonempty}"], "--json"),
    ("evaluate", [*EVAL, "{good}", "--env-option", "dt=0"], "invalid dt=0"),
    ("render", ["--env", "nope", *RENDER[2:]], "unknown environment 'nope'"),
    ("render", [*RENDER[:4]], "nothing to write: pass --out VIDEO and/or --strip IMAGE"),
    ("render", [*RENDER[:4], "--out", "{nonempty}"], "--out '"),
    ("render", [*RENDER[:4], "--strip", "{a_file}/strip.png"], "--strip '"),
    ("render", [*RENDER, "--width", "63"], "--width 63 and --height 480 must be even and ≥ 64"),
    ("render", [*RENDER, "--fps", "0"], "fps and slowdown must be > 0, got 0"),
    ("render", [*RENDER, "--duration", "0.01"], "--duration 0.01 s is under two steps"),
    ("render", [*RENDER, "--slowdown", "x"], "Error parsing --slowdown"),
    ("render", [*EVAL, "{nonempty}/missing.npz", "--out", "x.gif"], "does not exist"),
    ("render", [*RENDER, "--drop-height", "0.5"], "--drop-height sets the leg's fixed drop"),
    ("compare", ["--env", "nope", *COMPARE[2:]], "unknown environment 'nope'"),
    ("compare", [*COMPARE[:-1], "{a_file}"], "is a file, not a directory"),
    ("compare", [*COMPARE[:-1], "{a_file}/sub"], "--out '"),
    ("compare", [*COMPARE, "--seeds", "0"], "--seeds, --env-steps, --num-evals and"),
    ("compare", [*COMPARE, "--first-seed", "-1"], "invalid --first-seed=-1; valid: an integer 0"),
    ("compare", [*COMPARE, "--env-steps", "-5"], "must be ≥ 1"),
    ("compare", [*COMPARE, "--methods", "tdpo,ppq"], "ppq"),
    ("compare", [*COMPARE, "--option", "tdpo:discount=0.9"], "bad --option 'tdpo:discount=0.9'"),
    ("compare", [*COMPARE, "--env-option", "dt=-1"], "invalid dt=-1"),
    ("hpo", ["--env", "nope", *HPO[2:]], "unknown environment 'nope'"),
    ("hpo", [*HPO[:-1], "{a_file}"], "--out-dir '"),
    ("hpo", [*HPO, "--trials", "0"], "counts must be ≥ 1, got {'trials': 0}"),
    ("hpo", [*HPO, "--seeds", "-1"], "counts must be ≥ 1, got {'seeds': -1}"),
    ("hpo", [*HPO, "--eval-discount", "1.5"], "eval_discount=1.5; valid: 0 < γ < 1"),
    ("hpo", [*HPO, "--objective", "best_last_k", "--last-k", "0"], "last_k=0 must be in 1"),
    ("hpo", [*HPO, "--batch", "two"], "Error parsing --batch"),
    ("hpo", [*HPO, "--storage", "hpo.db"], "is not a database URL; for SQLite: sqlite:///hpo.db"),
    ("hpo", [*HPO, "--set", "num_pairs=0"], "invalid num_pairs=0"),
    ("export", [*EXPORT[:-1], "{a_file}"], "--out '"),
    ("export", [*EXPORT, "--json", "{nonempty}"], "--json '"),
    ("export", [*EXPORT, "--check-samples", "0"], "--check-samples must be ≥ 1, got 0"),
    ("export", [*EXPORT, "--name", "a-b"], "'a-b' is not a C identifier"),
    ("export", [*EXPORT_ANY, "--format", "onnx", "--bench"], "--bench times the C export"),
    ("export", ["--policy", "{truncated}", *EXPORT[2:]], "is not a readable policy .npz"),
    ("export", [*EXPORT_ANY, "--format", "zip"], "--format"),
    # Issue 19: values that mean something else, repeated flags, and non-finite policies.
    ("train", ["--env", "pendulum", "--seed", "1", "--seed", "2"], "--seed is given more than"),
    ("train", ["--env", "pendulum", "--x64", "--no-x64"], "is given more than once"),
    (
        "train",
        ["--env", "pendulum", "--env-option", "dt=0.04", "--env-option", "dt=0.05"],
        "--env-option sets 'dt' more than once",
    ),
    ("train", ["--env", "pendulum", "--seed", "4294967296"], "invalid seed=4294967296; valid"),
    ("train", ["--env", "pendulum", "--seed", "-1"], "invalid seed=-1; valid: an integer 0 ≤"),
    ("train", ["--config", "{x64_no}"], "invalid x64='no'; valid: True or False"),
    ("train", ["--config", "{seed_abc}"], "invalid seed='abc'"),
    ("train", ["--config", "{seed_float}"], "invalid seed=1.5"),
    (
        "train",
        ["--env", "pendulum", "--env-option", "episode_length=1", "--horizon", "20"],
        "invalid horizon=20: pendulum's episodes are 1 steps long",
    ),
    ("train", ["--env", "pendulum", "--num-pairs", "1000000000"], "valid: fewer than 2**32"),
    ("train", ["--env", "pendulum", "--log", "tensorboard", "--log", "none"], "--log is given"),
    ("sweep", ["--env", "pendulum", "--set", "horizon=500"], "pendulum's episodes are 200 steps"),
    (
        "sweep",
        ["--env", "pendulum", "--grid", "cg_damping=1", "--grid", "cg_damping=2"],
        "--grid names 'cg_damping' twice",
    ),
    ("sweep", ["--env", "pendulum", "--seeds", "2", "--seeds", "3"], "--seeds is given more"),
    ("evaluate", [*EVAL, "{good}", "--horizon", "100000"], "invalid --horizon=100000"),
    ("evaluate", [*EVAL, "{good}", "--seed", "-5"], "invalid seed=-5"),
    ("evaluate", [*EVAL, "{zero_std}"], "transform.obs_std[1] = 0.0; every element must be"),
    ("evaluate", [*EVAL, "{nan_scale}"], "transform.action_scale[0] = nan"),
    (
        "render",
        [*RENDER, "--strip-times", "5", "-1", "--duration", "0.5"],
        "--strip-times 5 is outside the episode drawn; valid: times in 0 … 0.5 s",
    ),
    ("render", [*RENDER, "--duration", "100000"], "invalid --duration 100000.0 s"),
    ("render", [*RENDER[:2], "--policy", "{nan_policy}", *RENDER[4:]], "is not finite"),
    (
        "compare",
        [*COMPARE, "--methods", "tdpo,ppo", "--option", "ppo.learning_rate=-1"],
        "invalid --option ppo.learning_rate=-1; valid: a finite number > 0",
    ),
    (
        "compare",
        [*COMPARE, "--methods", "ppo", "--option", "ppo.nosuch=1"],
        "ppo has no setting 'nosuch'",
    ),
    (
        "compare",
        [*COMPARE, "--methods", "tdpo,trpo", "--option", "trpo.gamma=2"],
        "invalid --option trpo.gamma=2",
    ),
    ("compare", [*COMPARE, "--option", "tdpo.num_pairs=0"], "invalid num_pairs=0"),
    (
        "compare",
        [*COMPARE, "--option", "ppo.gamma=0.9", "--option", "ppo.gamma=0.8"],
        "--option ppo.gamma is given more than once",
    ),
    ("compare", ["--env", "brax:nosuch", *COMPARE[2:]], "unknown Brax task 'brax:nosuch'"),
    ("compare", [*COMPARE, "--horizon", "100000"], "invalid --horizon=100000"),
    ("hpo", [*HPO, "--set", "horizon=500"], "pendulum's episodes are 200 steps long"),
    ("hpo", [*HPO, "--eval-seed", "-1"], "invalid eval_seed=-1"),
    ("hpo", [*HPO, "--set", "num_pairs=4", "--set", "num_pairs=8"], "sets 'num_pairs' more"),
    ("export", [*EXPORT, "--name", "int"], "name 'int' is reserved in C"),
    ("export", ["--policy", "{nan_policy}", *EXPORT[2:]], "is not finite"),
    ("export", ["--policy", "{inf_policy}", *EXPORT_ANY[2:], "--format", "onnx"], "not finite"),
    ("export", ["--policy", "{nan_policy}", *EXPORT_ANY[2:], "--format", "onnx"], "not finite"),
]


def save_arrays(path, **arrays):
    np.savez(path, **arrays)
    return path


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("inputs")
    files = {"nonempty": root / "nonempty", "a_file": root / "a_file.txt"}
    files["nonempty"].mkdir()
    (files["nonempty"] / "notes.txt").write_text("my notes")
    files["a_file"].write_text("not a directory")
    files["scratch"] = root / "scratch"  # where a case that fails before writing would write
    env = envs.make("pendulum")
    config, hparams = for_env(env)
    run = root / "run"
    run.mkdir()
    record = {"env": "pendulum", "env_options": {}, "seed": 0, "num_iterations": 5, "x64": False,
              "config": dataclasses.asdict(config), "hparams": hparams._asdict()}  # fmt: skip
    (run / "config.json").write_text(json.dumps(record))
    files["run"] = run
    files["bad_json_run"] = root / "bad_json_run"
    files["bad_json_run"].mkdir()
    (files["bad_json_run"] / "config.json").write_text('{"env": "pend')
    good = init_policy(jax.random.PRNGKey(0), 3, 1, (8,))
    files["good"] = root / "good.npz"
    save_policy(files["good"], good)
    data = files["good"].read_bytes()
    (root / "truncated.npz").write_bytes(data[: len(data) // 2])
    files["truncated"] = root / "truncated.npz"
    files["text"] = root / "text.npz"
    files["text"].write_text("fc1.weight = 1, 2, 3\n")
    files["npy"] = root / "single.npy"
    np.save(files["npy"], np.zeros(3))
    w1, b1 = np.zeros((8, 3), np.float32), np.zeros(8, np.float32)
    w2, b2 = np.zeros((1, 8), np.float32), np.zeros(1, np.float32)
    layers = {"fc1.weight": w1, "fc1.bias": b1, "fc2_mu.weight": w2, "fc2_mu.bias": b2}
    variants = {
        "bias_shape": {**layers, "fc1.bias": np.zeros(3, np.float32)},
        "no_bias": {k: v for k, v in layers.items() if k != "fc2_mu.bias"},
        "chain": {**layers, "fc2_mu.weight": np.zeros((1, 5), np.float32)},
        "nan_policy": {**layers, "fc1.weight": np.full((8, 3), np.nan, np.float32)},
        "no_output": {"fc1.weight": w1, "fc1.bias": b1, "fc2.weight": w2, "fc2.bias": b2},
        "bad_key": {**layers, "actor.weight": w1},
        "int_policy": {k: v.astype(np.int32) for k, v in layers.items()},
    }
    variants["inf_policy"] = {**layers, "fc2_mu.bias": np.full(1, np.inf, np.float32)}
    for name, arrays in variants.items():
        files[name] = save_arrays(root / f"{name}.npz", **arrays)
    transform = {"transform.squash": np.array("tanh"), "transform.action_scale": np.ones(1),
                 "transform.obs_mean": np.zeros(3), "transform.obs_std": np.ones(3)}  # fmt: skip
    bad_transforms = {
        "zero_std": {"transform.obs_std": np.array([1.0, 0.0, 1.0])},
        "nan_scale": {"transform.action_scale": np.array([np.nan])},
    }
    for name, change in bad_transforms.items():
        files[name] = save_arrays(root / f"{name}.npz", **layers, **{**transform, **change})
    configs = {"x64_no": {"env": "pendulum", "x64": "no"},
               "seed_abc": {"env": "pendulum", "seed": "abc"},
               "seed_float": {"env": "pendulum", "seed": 1.5}}  # fmt: skip
    for name, content in configs.items():
        files[name] = root / f"{name}.json"
        files[name].write_text(json.dumps(content))
    return files


def fill(args, inputs):
    return [a.format(**{k: str(v) for k, v in inputs.items()}) for a in args]


@pytest.mark.parametrize(("command", "args", "expected"), CASES,
                         ids=[f"{c}-{i}" for i, (c, _, _) in enumerate(CASES)])  # fmt: skip
def test_bad_command_input_is_one_clear_line(command, args, expected, inputs, capsys):
    before = {p: p.read_bytes() for p in inputs["nonempty"].iterdir()}
    with pytest.raises(SystemExit) as stop:
        COMMANDS[command](fill(args, inputs))
    err = capsys.readouterr().err
    assert stop.value.code not in (0, None)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    assert expected in lines[0], lines[0]
    assert {p: p.read_bytes() for p in inputs["nonempty"].iterdir()} == before  # nothing lost
    assert [p for p in inputs["scratch"].rglob("*") if p.is_file()] == []  # nothing written


def hp(**changes):
    env = envs.make("pendulum")
    return env, *for_env(env)[0:1], for_env(env)[1]._replace(**changes)


API_CASES = [
    ("fit with a hand-built discount", lambda: fit(*hp(discount=1.5), jax.random.PRNGKey(0), 1),
     "invalid discount=1.5"),
    ("fit with NaN damping", lambda: fit(*hp(cg_damping=math.nan), jax.random.PRNGKey(0), 1),
     "invalid cg_damping=nan"),
    ("fit with no budget", lambda: fit(*hp(), jax.random.PRNGKey(0)), "exactly one of"),
    ("fit with 0 iterations", lambda: fit(*hp(), jax.random.PRNGKey(0), 0),
     "num_iterations=0 must be ≥ 1"),
    ("make_train with concrete inf σ₀",
     lambda: make_train(*hp()[:2], 1)(jax.random.PRNGKey(0), hp(init_exploration_std=math.inf)[2]),
     "invalid init_exploration_std=inf"),
    ("make_train with 0 iterations", lambda: make_train(*hp()[:2], 0), "num_iterations=0"),
    ("for_env with a float horizon", lambda: for_env(envs.make("pendulum"), horizon=2.5),
     "invalid horizon=2.5; valid: an integer"),
    ("for_env with a string discount", lambda: for_env(envs.make("pendulum"), discount="x"),
     "invalid discount='x'"),
    ("for_env with an unknown mode", lambda: for_env(envs.make("pendulum"), perturbation="foo"),
     "valid: one of 'reference', 'coverage'"),
    ("for_env with an int for a bool", lambda: for_env(envs.make("pendulum"), line_search=1),
     "invalid line_search=1; valid: True or False"),
    ("make an env with negative dt", lambda: envs.make("pendulum", dt=-0.05), "invalid dt=-0.05"),
    ("make the leg with a coarse physics step", lambda: envs.make("leg", physics_timestep=0.01),
     "physics_timestep ≤ 1/inner_rate"),
    ("a sweep lane with NaN", lambda: validate_hparams(HParams(cg_damping=np.array([1.0, np.nan]))),
     "invalid cg_damping=nan (lane 1)"),
    ("run_sweep with a bad grid value",
     lambda: run_sweep(envs.make("pendulum"), {"discount": [0.9, 2.0]}, [0], 1),
     "invalid discount=2.0"),
    ("run options", lambda: RunOptions(keep_checkpoints=0).validate(), "keep_checkpoints=0"),
    ("save a NaN policy", lambda: save_policy(os.devnull, {"fc1_mu": {
        "weight": np.full((1, 3), np.nan), "bias": np.zeros(1)}}), "not finite"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "call", "expected"), API_CASES,
                         ids=[c[0] for c in API_CASES])  # fmt: skip
def test_bad_api_input_raises_a_clear_value_error(name, call, expected):
    with pytest.raises(ValueError) as error:
        call()
    assert expected in str(error.value)
    assert "\n" not in str(error.value)


def test_load_policy_of_a_damaged_zip_is_a_value_error(tmp_path):
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("fc1.weight.npy", b"\x93NUMPY garbage")
    (tmp_path / "p.npz").write_bytes(buffer.getvalue())
    with pytest.raises(ValueError, match="is not a readable policy"):
        load_policy(tmp_path / "p.npz")


def test_default_run_dirs_never_collide(tmp_path):
    dirs = {default_run_dir("pendulum", 0, root=tmp_path) for _ in range(20)}
    assert len(dirs) == 20 and all(d.is_dir() for d in dirs)


def test_the_table_is_long_enough():
    assert len(CASES) + len(API_CASES) >= 40
