"""The command line as a user runs it: --help, a tiny end-to-end run, clear errors."""

import functools
import json
import os

import numpy as np
import pytest
from support import REPO
from support.cli import run_module

from tdpo_jax.policy import load_policy

train_cli = functools.partial(run_module, "tdpo_jax.train")


def test_help_documents_every_option_with_its_default():
    result = train_cli("--help")
    assert result.returncode == 0
    for flag in (
        "--env",
        "--iterations",
        "--x64",
        "--num-pairs",
        "--wasserstein-coef",
        "--cg-damping",
        "--line-search-states",
        "--perturbation",
    ):
        assert flag in result.stdout
    assert "default: 100" in result.stdout  # --iterations
    assert "else 2.0" in result.stdout  # --cg-damping's reference default


def test_tiny_end_to_end_run(tmp_path):
    run_dir = tmp_path / "run"
    result = train_cli(
        "--env",
        "pendulum",
        "--iterations",
        "3",
        "--chunk",
        "2",
        "--horizon",
        "20",
        "--num-pairs",
        "4",
        "--line-search-states",
        "2",
        "--run-dir",
        str(run_dir),
    )
    assert result.returncode == 0, result.stderr
    assert "payoff" in result.stdout and "done: 3 iterations" in result.stdout
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [row["iteration"] for row in rows] == [1, 2, 3]
    assert rows[-1]["env_steps"] == 3 * (2 * 4 + 9 * 2) * 20
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["final_normalized_payoff"] == rows[-1]["normalized_payoff"]
    config = json.loads((run_dir / "config.json").read_text())
    assert config["config"]["horizon"] == 20 and config["env"] == "pendulum"
    params = load_policy(run_dir / "policy.npz")
    assert params["fc1"]["weight"].shape == (64, 3)
    assert np.all(np.isfinite(params["fc3_mu"]["weight"]))
    assert (run_dir / "learning_curve.png").stat().st_size > 0
    assert (run_dir / "checkpoint").is_dir()


def test_compile_cache_setting_names_a_folder_or_none(tmp_path):
    from tdpo_jax.cli import compile_cache_dir

    home = {"XDG_CACHE_HOME": str(tmp_path)}
    assert compile_cache_dir("off", "/given", home) is None
    assert compile_cache_dir("auto", "/given", home) == "/given"  # JAX_COMPILATION_CACHE_DIR
    assert compile_cache_dir("auto", None, home) == str(tmp_path / "tdpo_jax" / "jax")
    assert compile_cache_dir("auto", None, {}).endswith("/.cache/tdpo_jax/jax")
    assert compile_cache_dir(str(tmp_path / "new"), "/given", home) == str(tmp_path / "new")
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="a file, not a folder"):
        compile_cache_dir(str(tmp_path / "file"), None, home)
    with pytest.raises(ValueError, match="valid: auto, off or a folder"):
        compile_cache_dir(" ", None, home)


def test_a_rerun_reads_its_chunk_from_the_compile_cache(tmp_path):
    cache = tmp_path / "cache"
    tiny = ["--env", "pendulum", "--iterations", "2", "--chunk", "2", "--horizon", "20",
            "--num-pairs", "4", "--line-search-states", "2", "--log", "none",
            "--compile-cache", str(cache)]  # fmt: skip
    env = {**os.environ, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    first = run_module("tdpo_jax.train", *tiny, "--run-dir", str(tmp_path / "a"), env=env)
    assert first.returncode == 0, first.stderr
    assert f"compile cache: {cache}" in first.stdout
    entries = sorted(path.name for path in cache.iterdir())
    assert any(name.startswith("jit_chunk") for name in entries), entries
    logged = {**env, "JAX_LOG_COMPILES": "1"}  # JAX then logs its cache hits as warnings
    second = run_module("tdpo_jax.train", *tiny, "--run-dir", str(tmp_path / "b"), env=logged)
    assert second.returncode == 0, second.stderr
    assert "Persistent compilation cache hit for 'jit_chunk'" in second.stderr
    # A resumed run's state comes from orbax; placed as a fresh one's, it reads the same program
    # (it compiled anew, ~100 s of a GPU with the rollout kernel, until 2026-12-25).
    resume = ["--resume", str(tmp_path / "a"), "--iterations", "4", "--chunk", "2", "--log", "none"]
    resumed = run_module("tdpo_jax.train", *resume, "--compile-cache", str(cache), env=logged)
    assert resumed.returncode == 0, resumed.stderr
    assert "Persistent compilation cache hit for 'jit_chunk'" in resumed.stderr
    chunks = [path.name for path in cache.iterdir() if path.name.startswith("jit_chunk")]
    assert len(chunks) == 1, chunks
    rows = [
        [json.loads(line) for line in (tmp_path / run / "metrics.jsonl").read_text().splitlines()]
        for run in "ab"
    ]
    for row in (*rows[0], *rows[1]):  # the clocks differ; every number of the run is the same
        del row["wall_time_s"], row["elapsed_s"]
    assert rows[0][:2] == rows[1] and len(rows[0]) == 4  # run a went on to 4 iterations


def test_unknown_env_is_a_clear_error():
    result = train_cli("--env", "nope", "--iterations", "1")
    assert result.returncode != 0
    assert "unknown environment 'nope'" in result.stderr
    assert "pendulum_nlr_v1" in result.stderr  # the valid names are listed


def test_invalid_options_are_clear_errors():
    bogus = train_cli("--env", "pendulum", "--bogus-flag", "1")
    assert bogus.returncode != 0 and "bogus-flag" in bogus.stderr
    bad_value = train_cli("--env", "pendulum", "--discount", "1.5")
    assert bad_value.returncode == 2
    assert "invalid discount=1.5" in bad_value.stderr and "0 < discount < 1" in bad_value.stderr
    bad_env_option = train_cli("--env", "pendulum", "--env-option", "nosuch=3")
    assert bad_env_option.returncode == 2 and "nosuch" in bad_env_option.stderr
    bad_cache = train_cli("--env", "pendulum", "--compile-cache", "/dev/null")
    assert bad_cache.returncode == 2 and "invalid --compile-cache '/dev/null'" in bad_cache.stderr


def test_help_after_env_shows_that_envs_defaults():
    result = train_cli("--env", "pendulum_nlr_v1", "--help")
    assert result.returncode == 0
    text = " ".join(result.stdout.replace("│", " ").split())  # the help wraps lines in a box
    assert "(default: 0.01 for pendulum_nlr_v1; reference 2.0)" in text  # --cg-damping
    assert "(default: 128 for pendulum_nlr_v1; reference 252)" in text  # --num-pairs


COMMANDS = ("train", "sweep", "bench", "evaluate", "render", "compare", "hpo", "export")
CLI_ONLY_NAMES = ("sys.argv", "jax.config.update")


def _cli_uses(path) -> list[str]:
    """What in a module belongs to the CLI alone: importing tyro, reading sys.argv, setting a
    JAX flag (jax.config.update)."""
    import ast

    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [f"import {a.name}" for a in node.names if a.name.split(".")[0] == "tyro"]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "tyro":
            found.append(f"from {node.module} import")
        elif isinstance(node, ast.Attribute) and ast.unparse(node) in CLI_ONLY_NAMES:
            found.append(ast.unparse(node))
    return found


def test_only_the_cli_parses_argv_or_sets_jax_flags():
    """Library modules (every command's package included) leave argv and JAX flags to
    tdpo_jax/cli/."""
    root = REPO
    library = [
        path
        for path in [*root.glob("src/tdpo_jax/**/*.py"), *root.glob("envs/**/*.py")]
        if "cli" not in path.relative_to(root).parts and path.name != "__main__.py"
    ]
    offenders = {str(p.relative_to(root)): uses for p in library if (uses := _cli_uses(p))}
    assert offenders == {}
    scanned = {str(p.relative_to(root)) for p in library}
    assert {f"src/tdpo_jax/{c}/__init__.py" for c in COMMANDS} <= scanned  # commands' library
    uses = set(_cli_uses(root / "src/tdpo_jax/cli/__init__.py"))
    assert uses == {"import tyro", "sys.argv", "jax.config.update"}


def test_every_command_package_only_hands_over_to_its_cli_module():
    """`python -m tdpo_jax.<command>` runs <command>/__main__.py, which only calls
    tdpo_jax.cli.<command>.main, and that module parses argv through `cli.parse_args`."""
    root = REPO / "src/tdpo_jax"
    mains = sorted(root.glob("*/__main__.py"))
    assert {m.parent.name for m in mains} == set(COMMANDS)
    for main in mains:
        command = main.parent.name
        code = [line for line in main.read_text().splitlines()[1:] if line.strip()]
        assert code == [f"from tdpo_jax.cli.{command} import main", "main()"], main
        assert "parse_args(" in (root / "cli" / f"{command}.py").read_text()


def test_no_library_module_imports_the_cli():
    """The CLI is the top of the import graph: only tdpo_jax/cli/ and the __main__ entry points
    may import tdpo_jax.cli."""
    import ast

    root = REPO
    offenders = []
    for path in [*root.glob("src/tdpo_jax/**/*.py"), *root.glob("envs/**/*.py")]:
        if "cli" in path.relative_to(root).parts or path.name == "__main__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else []
            )
            if any(n == "tdpo_jax.cli" or n.startswith("tdpo_jax.cli.") for n in names):
                offenders.append(str(path.relative_to(root)))
    assert offenders == []


def test_config_file_sets_a_run_and_flags_override_it(tmp_path):
    # a best_config.json-style file (python -m tdpo_jax.hpo) starts a run with its settings;
    # a flag given beside it wins; the new run's config.json records what was used
    settings = {
        "env": "pendulum",
        "env_options": {"episode_length": 20},
        "seed": 3,
        "config": {"horizon": 20, "num_pairs": 4, "line_search_states": 2},
        "hparams": {"cg_damping": 0.25, "discount": 0.9},
        "x64": False,
    }
    path = tmp_path / "best_config.json"
    path.write_text(json.dumps(settings))
    run_dir = tmp_path / "run"
    result = train_cli("--config", str(path), "--discount", "0.8", "--iterations", "1",
                       "--run-dir", str(run_dir), "--log", "none")  # fmt: skip
    assert result.returncode == 0, result.stderr
    record = json.loads((run_dir / "config.json").read_text())
    assert record["env"] == "pendulum" and record["seed"] == 3
    assert record["env_options"] == {"episode_length": 20}
    assert record["config"]["num_pairs"] == 4 and record["config"]["horizon"] == 20
    assert record["hparams"]["cg_damping"] == 0.25 and record["hparams"]["discount"] == 0.8
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    result = train_cli("--config", str(bad), "--run-dir", str(tmp_path / "other"))
    assert result.returncode == 2
    assert "holds none of" in result.stderr and len(result.stderr.strip().splitlines()) == 1
