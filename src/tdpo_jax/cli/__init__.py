"""The command line: the only package that reads argv or sets JAX flags (top of the import graph).

One module per command, each with a `main(argv=None)`; `python -m tdpo_jax.<command>` runs it
through the command package's `__main__`:

    tdpo_jax.cli.train     python -m tdpo_jax.train     (and python -m tdpo_jax)
    tdpo_jax.cli.sweep     python -m tdpo_jax.sweep
    tdpo_jax.cli.bench     python -m tdpo_jax.bench
    tdpo_jax.cli.evaluate  python -m tdpo_jax.evaluate
    tdpo_jax.cli.render    python -m tdpo_jax.render
    tdpo_jax.cli.compare   python -m tdpo_jax.compare
    tdpo_jax.cli.hpo       python -m tdpo_jax.hpo
    tdpo_jax.cli.export    python -m tdpo_jax.export

Library modules never import this package.

Exit statuses, the same for every command (README, "What survives what"):

    0    done
    1    export only: the exported policy failed its check
    2    bad input (a flag, a --config file, a path, a policy file), said in one `error:` line
         before anything is written; a run directory that another process writes
    3    stopped on non-finite values (training: too many rejected iterations; evaluate,
         compare: a policy whose score is not finite)
    4    a run's own files could not be written while it trained (a full disk, a read-only
         directory): it stopped, with everything written before kept
    130  stopped by SIGINT (Ctrl-C), 143 by SIGTERM, with the state saved
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import sys
import types
import typing
from collections.abc import Callable
from typing import Any, NoReturn

from tdpo_jax.config import parse_env_options

__all__ = [
    "enable_x64",
    "exit_now",
    "exit_with_error",
    "given_flags",
    "parse_args",
    "parse_env_options",
    "run_or_exit",
]

# What bad input (a value, a path, a full disk) raises below the CLI: one line, exit status 2.
USER_ERRORS = (ValueError, OSError)
NON_FINITE, WRITE_FAILED = 3, 4


def exit_with_error(message: str, status: int = 2) -> NoReturn:
    """Prints `error: <message>` (one line) to stderr and exits with `status`."""
    print(f"error: {' '.join(str(message).split())}", file=sys.stderr, flush=True)
    sys.exit(status)


def exit_now(status: int) -> NoReturn:
    """Flushes stdout and stderr and leaves at once: after a stop request the device may still
    run a program that was cut short (a normal exit would wait for it), and what there was to
    save is saved by now."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)


def run_or_exit(fn: Callable[[], Any], also: tuple[type[Exception], ...] = ()) -> Any:
    """Runs `fn()`; a user error (USER_ERRORS, and the exception types in `also`, e.g. the
    ImportError of a missing optional extra) becomes one `error:` line on stderr and exit 2 (or
    the error's own `exit_status`: 3, 4), a served stop request the exit status of its signal,
    and a Ctrl-C that came before the command's own handling one line and exit 130."""
    from tdpo_jax.rundir.signals import StopRequested, command_handlers, restore_handlers

    previous = command_handlers()
    try:
        return fn()
    except StopRequested as stop:
        exit_now(stop.exit_status)
    except KeyboardInterrupt:
        exit_with_error("stopped by SIGINT (Ctrl-C) before the command finished", 130)
    except (*USER_ERRORS, *also) as error:
        status = getattr(error, "exit_status", 2)
        if status == WRITE_FAILED:  # a library thread may hang on the failed disk: leave at once
            print(f"error: {' '.join(str(error).split())}", file=sys.stderr, flush=True)
            exit_now(status)
        exit_with_error(str(error), status)
    finally:
        restore_handlers(previous)


def parse_args(cls: type, argv: list[str] | None, prog: str, description: str | None = None):
    """`tyro.cli(cls)`, with a parsing error (a bad value, an unknown or missing flag) said in one
    `error:` line instead of tyro's box, and exit status 2.

    Repeated flags are treated alike in every command (`merge_repeated_flags`): a flag that takes
    several values (--env-option, --set, --grid, …) accumulates them, any other flag given twice
    is refused.
    """
    import tyro

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        argv = merge_repeated_flags(cls, argv)
    except ValueError as error:
        exit_with_error(f"{error} (`{prog} --help` lists the options)")
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            return tyro.cli(cls, args=argv, prog=prog, description=description)
    except SystemExit as stop:
        if not stop.code:
            raise
        exit_with_error(f"{_one_line(captured.getvalue())} (`{prog} --help` lists the options)")


def _flag_table(cls: type, prefix: str = "") -> dict[str, tuple[str, str]]:
    """'--flag' → (field name, kind) for every flag of a dataclass: kind 'many' (a tuple field,
    several values), 'switch' (a bool: --name / --no-name) or 'one'. A nested dataclass field
    (e.g. the group flags of `cli.processes`) adds its own fields' flags, under `FIELD.` unless
    it is marked `tyro.conf.OmitArgPrefixes`."""
    import tyro

    hints = typing.get_type_hints(cls, include_extras=True)
    table: dict[str, tuple[str, str]] = {}
    for field in dataclasses.fields(cls):
        hint, aliases, extras = hints[field.name], [], []
        if typing.get_origin(hint) is typing.Annotated:
            hint, *extras = typing.get_args(hint)
            aliases = [a for e in extras for a in (getattr(e, "aliases", None) or ())]
        if typing.get_origin(hint) in (typing.Union, types.UnionType):
            hint = next(a for a in typing.get_args(hint) if a is not type(None))
        if dataclasses.is_dataclass(hint):
            omit = any(e is tyro.conf.OmitArgPrefixes for e in extras)
            table.update(_flag_table(hint, "" if omit else f"{prefix}{field.name}."))
            continue
        kind = "many" if typing.get_origin(hint) is tuple else "switch" if hint is bool else "one"
        names = [field.name.replace("_", "-"), field.name]
        if kind == "switch":
            names += [f"no-{field.name.replace('_', '-')}", f"no_{field.name}"]
        for name in [*(f"--{prefix}{n}" for n in names), *aliases]:
            table[name] = (f"{prefix}{field.name}", kind)
    return table


def _is_flag(token: str) -> bool:
    return token.startswith("--") or token == "-h"


def merge_repeated_flags(cls: type, argv: list[str]) -> list[str]:
    """argv with every repeated multi-value flag merged into its first place (`--env-option a=1
    --env-option b=2` → `--env-option a=1 b=2`).

    Raises:
      ValueError: a single-value flag or a switch given more than once.
    """
    table = _flag_table(cls)
    out: list[Any] = []
    values: dict[str, list[str]] = {}
    seen: dict[str, str] = {}
    i = 0
    while i < len(argv):
        token = argv[i]
        if token == "--":
            out += argv[i:]
            break
        name, has_value, inline = token.partition("=")
        if not _is_flag(token) or name not in table:
            out.append(token)  # a value, or an unknown flag that tyro reports
            i += 1
            continue
        field, kind = table[name]
        if kind != "many":
            if field in seen:
                raise ValueError(
                    f"{name} is given more than once (also as {seen[field]}); give it once"
                )
            seen[field] = name
            out.append(token)
            i += 1
            continue
        j = i + 1
        given = [inline] if has_value else []
        if not has_value:
            while j < len(argv) and not _is_flag(argv[j]):
                given.append(argv[j])
                j += 1
        if field not in values:
            values[field] = []
            out.append((name, field))  # expanded below, once all its values are known
        values[field] += given
        i = j
    merged: list[str] = []
    for item in out:
        if isinstance(item, tuple):
            merged += [item[0], *values[item[1]]]
        else:
            merged.append(item)
    return merged


def given_flags(cls: type, argv: list[str]) -> set[str]:
    """The fields of `cls` whose flags appear in argv (to tell an explicit value from a default:
    a resumed run keeps its own options unless a flag says otherwise)."""
    table = _flag_table(cls)
    return {table[t.partition("=")[0]][0] for t in argv if t.partition("=")[0] in table}


def _one_line(box: str) -> str:
    """The message of a tyro error box, its help excerpts left out, as one line."""
    lines = [line.strip(" │╭╮╰╯─") for line in box.splitlines()]
    kept = []
    for line in lines[1:]:  # lines[0] is the box's title ("Value error", "Required options")
        if line.startswith(("Argument helptext", "For full helptext")):
            break
        if line:
            kept.append(line)
    return " ".join(kept) or box.strip()


def enable_x64(on: bool) -> None:
    """Turns on float64 before any array is made (a JAX flag: set only here, in the CLI)."""
    if on:
        import jax

        jax.config.update("jax_enable_x64", True)


def compile_cache_dir(
    setting: str, configured: str | None, environ: typing.Mapping[str, str]
) -> str | None:
    """Where JAX's persistent compilation cache goes for `--compile-cache SETTING`: "off" none;
    "auto" the cache JAX already has (`JAX_COMPILATION_CACHE_DIR`, or set in code) or else
    `$XDG_CACHE_HOME/tdpo_jax/jax` (default `~/.cache/...`); anything else is the folder."""
    if setting == "off":
        return None
    if setting == "auto":
        if configured:
            return configured
        base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return os.path.join(base, "tdpo_jax", "jax")
    if not setting.strip():
        raise ValueError(f"invalid --compile-cache {setting!r} (valid: auto, off or a folder)")
    if os.path.exists(setting) and not os.path.isdir(setting):
        raise ValueError(
            f"invalid --compile-cache {setting!r}: a file, not a folder (valid: auto, off or a "
            "folder)"
        )
    return setting


def use_compile_cache(setting: str) -> str | None:
    """Points JAX's persistent compilation cache at `compile_cache_dir(setting, …)` (a JAX flag:
    set only here, in the CLI) and returns the folder (None: off). A rerun or a `--resume` of the
    same program on the same kind of device then reads its executable instead of compiling it
    (the leg's chunk with the rollout kernel on an H200: 103 s, then 5-7 s; BENCHMARKS.md)."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    folder = compile_cache_dir(setting, jax.config.jax_compilation_cache_dir, os.environ)
    if folder != jax.config.jax_compilation_cache_dir:
        jax.config.update("jax_compilation_cache_dir", folder)
        compilation_cache.reset_cache()  # JAX reads the folder once, at its first compile
    return folder
