"""Commands as a user runs them: `python -m <module> ARGS` in a subprocess of this interpreter."""

import subprocess
import sys


def run_module(module, *args, cwd=None, env=None, timeout=600):
    """Runs `python -m module *args`; returns the CompletedProcess with stdout/stderr as text."""
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout,
    )  # fmt: skip


def start_module(module, *args, cwd=None, env=None):
    """Starts `python -m module *args` without waiting for it (its output discarded), e.g. to
    kill it midway; returns the Popen."""
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
