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
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Callable
from typing import Any, NoReturn

from tdpo_jax.config import parse_env_options

__all__ = ["enable_x64", "exit_with_error", "parse_args", "parse_env_options", "run_or_exit"]

# What bad input (a value, a path, a full disk) raises below the CLI: one line, exit status 2.
USER_ERRORS = (ValueError, OSError)


def exit_with_error(message: str, status: int = 2) -> NoReturn:
    """Prints `error: <message>` (one line) to stderr and exits with `status`."""
    print(f"error: {' '.join(str(message).split())}", file=sys.stderr)
    sys.exit(status)


def run_or_exit(fn: Callable[[], Any], also: tuple[type[Exception], ...] = ()) -> Any:
    """Runs `fn()`; a user error (USER_ERRORS, and the exception types in `also`, e.g. the
    ImportError of a missing optional extra) becomes one `error:` line on stderr and exit 2."""
    try:
        return fn()
    except (*USER_ERRORS, *also) as error:
        exit_with_error(str(error))


def parse_args(cls: type, argv: list[str] | None, prog: str, description: str | None = None):
    """`tyro.cli(cls)`, with a parsing error (a bad value, an unknown or missing flag) said in one
    `error:` line instead of tyro's box, and exit status 2."""
    import tyro

    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            return tyro.cli(cls, args=argv, prog=prog, description=description)
    except SystemExit as stop:
        if not stop.code:
            raise
        exit_with_error(f"{_one_line(captured.getvalue())} (`{prog} --help` lists the options)")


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
