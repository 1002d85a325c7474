"""Importing the scripts of experiments/ (not a package) in tests."""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType

from support import REPO


def load_experiment(path: str) -> ModuleType:
    """The script at experiments/`path` (e.g. "e8_split.py") as a module, registered in
    sys.modules under its stem (dataclasses resolve a script's annotations through it)."""
    script = REPO / "experiments" / path
    spec = importlib.util.spec_from_file_location(script.stem, script)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
