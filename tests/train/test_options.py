"""One run-options object: its defaults exist once (every host class and the train command's
flags take them from `RunOptions`), and it is validated once, when it is made."""

import dataclasses
import inspect

import pytest

from tdpo_jax.cli import train as train_cli
from tdpo_jax.rundir.checkpoint import RunCheckpoints
from tdpo_jax.train import ChunkRunner, ChunkSizer, fit
from tdpo_jax.train.options import DEFAULTS, RunOptions, flag_of, run_flags


def test_the_host_defaults_are_the_run_options_defaults():
    defaults = RunOptions()
    assert inspect.signature(ChunkSizer).parameters["target_s"].default == defaults.chunk_seconds
    heartbeat = inspect.signature(ChunkRunner).parameters["heartbeat_s"].default
    assert heartbeat == defaults.heartbeat_s
    # fit takes the options (or their fields by name) instead of copies of the defaults
    assert "options" in inspect.signature(fit).parameters
    for name in ("chunk_seconds", "max_consecutive_rejections", "heartbeat_s"):
        assert name not in inspect.signature(fit).parameters
    # checkpoints read their schedule from the options; made bare they only read
    checkpoint = inspect.signature(RunCheckpoints).parameters
    assert checkpoint["keep"].default is None and checkpoint["every_s"].default is None
    assert defaults == DEFAULTS


def test_the_train_command_generates_its_run_flags_from_the_options():
    fields = {f.name: f for f in dataclasses.fields(train_cli.train_args_class())}
    for flag, name, _, help_text, hint in run_flags():
        assert flag in fields, flag
        assert help_text and hint.startswith("(default: ")
        default = fields[flag].default
        assert default == (",".join(DEFAULTS.log) if name == "log" else getattr(DEFAULTS, name))
    assert flag_of("chunk_size") == "--chunk"
    assert flag_of("max_consecutive_rejections") == "--max-rejections"
    assert flag_of("keep_checkpoints") == "--keep-checkpoints"


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"chunk_size": 0}, "invalid chunk_size=0 (--chunk); valid: an integer ≥ 1"),
        ({"chunk_seconds": float("inf")}, "invalid chunk_seconds=inf (--chunk-seconds)"),
        ({"keep_checkpoints": 2.5}, "invalid keep_checkpoints=2.5 (--keep-checkpoints)"),
        ({"checkpoint": "no"}, "invalid checkpoint='no' (--checkpoint); valid: True or False"),
        ({"log": ("tensorbord",)}, "unknown target(s) ['tensorbord']"),
        ({"sink_timeout_s": 0}, "invalid sink_timeout_s=0.0 (--sink-timeout-s)"),
    ],
)
def test_options_are_checked_when_made(changes, expected):
    with pytest.raises(ValueError) as error:
        RunOptions(**changes)
    assert expected in str(error.value)
    with pytest.raises(ValueError):
        DEFAULTS.replace(**changes)


def test_saved_options_are_read_back_with_changes():
    saved = dataclasses.asdict(RunOptions(chunk_size=4, log=()))
    saved["log"] = list(saved["log"])  # as config.json holds it
    saved["from_a_newer_version"] = 1
    options = RunOptions.from_record(saved, keep_checkpoints=5)
    assert options == RunOptions(chunk_size=4, log=(), keep_checkpoints=5)
    with pytest.raises(TypeError, match="run options are the fields of RunOptions"):
        fit(None, None, None, None, 1, nosuch=1)
