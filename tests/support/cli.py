"""Commands as a user runs them: `python -m <module> ARGS` in a subprocess of this interpreter."""

import subprocess
import sys


def run_module(module, *args, cwd=None, env=None, timeout=600):
    """Runs `python -m module *args`; returns the CompletedProcess with stdout/stderr as text."""
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout,
    )  # fmt: skip
