"""Commands as a user runs them: `python -m <module> ARGS` in a subprocess of this interpreter,
run to the end (`run_module`) or watched while it runs (`Child`), and the faults a test injects
into one (`file_size_limit`, `without_root_override`)."""

import os
import subprocess
import sys
import threading
import time
from pathlib import Path


def run_module(module, *args, cwd=None, env=None, timeout=600, fault=None):
    """Runs `python -m module *args` (under `fault`, see `command`); returns the
    CompletedProcess with stdout/stderr as text."""
    return subprocess.run(
        command(module, args, fault), capture_output=True, text=True, cwd=cwd, env=env,
        timeout=timeout,
    )  # fmt: skip


# Sets a fault up in the child itself, then execs `python -m module args`: no preexec_fn, whose
# fork from this multithreaded (JAX) process Python warns against. An rlimit and the bounding
# set of capabilities both hold across the exec.
_LAUNCH = """
import ctypes, os, resource, sys
fault, module, *args = sys.argv[1:]
kind, _, value = fault.partition("=")
if kind == "file_size":
    resource.setrlimit(resource.RLIMIT_FSIZE, (int(value), int(value)))
elif kind == "no_root_override" and os.geteuid() == 0:
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")
os.execv(sys.executable, [sys.executable, "-m", module, *args])
"""


def command(module, args, fault=None):
    """argv of `python -m module args`, under `fault` if given (`file_size_limit`,
    `without_root_override`)."""
    if fault is None:
        return [sys.executable, "-m", module, *args]
    return [sys.executable, "-c", _LAUNCH, fault, module, *args]


def compile_cache_env(cache_dir):
    """The environment of child processes that share a persistent JAX compilation cache in
    `cache_dir` (set for the children only), so that each program compiles once per session."""
    return {
        **os.environ,
        "JAX_COMPILATION_CACHE_DIR": str(cache_dir),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
    }


class Child:
    """`python -m module ARGS` in a subprocess; its output lines (stdout and stderr together)
    collected as they come."""

    def __init__(self, args, cwd, env, module="tdpo_jax.train", fault=None):
        self.proc = subprocess.Popen(
            command(module, args, fault), cwd=cwd, env=env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        self.lines = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    def said(self, text):
        return any(text in line for line in self.lines)

    def finish(self, timeout=300):
        self.proc.wait(timeout=timeout)
        self.reader.join(timeout=10)
        return self.proc.returncode, "".join(self.lines)


def wait_for(condition, timeout=240, poll=0.002):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(poll)
    return False


def file_size_limit(kib):
    """A fault: every file the child writes is limited to `kib` KiB (`ulimit -f`), a full disk
    file by file (a write past it fails with EFBIG, "File too large")."""
    return f"file_size={kib * 1024}"


def without_root_override():
    """A fault setting under which file modes bind the child even when the tests run as root:
    root's CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH are dropped from the child's capability
    bounding set, so a directory made read-only is read-only to it. Nothing for other users."""
    return "no_root_override"


def set_writable(path, writable):
    """chmod `path` and everything under it: u+w (and back to its owner's rw) or a−w."""
    path = Path(path)
    for p in [path, *path.rglob("*")]:
        mode = p.stat().st_mode
        p.chmod(mode | 0o200 if writable else mode & ~0o222)


def start_module(module, *args, cwd=None, env=None):
    """Starts `python -m module *args` without waiting for it (its output discarded), e.g. to
    kill it midway; returns the Popen."""
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
