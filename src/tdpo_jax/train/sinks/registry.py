"""The registry of the extra metric sinks that `--log` names (`RunOptions.log`).

A sink is one module in this package that registers a factory:

    @register("tensorboard", "TensorBoard event files in <run_dir>/tensorboard")
    def open_tensorboard(context: SinkContext) -> Sink:
        return TensorBoardSink(context.run_dir / "tensorboard", purge_step=context.purge_step)

Every module of the package is imported the first time the registry is read, so a new sink is
one new file and nothing else: no list to extend, no flag to add (`--log` takes its name, and
`--help` lists it). A factory's heavy imports belong inside it, so that listing the sinks stays
cheap, and a `check` (e.g. that an optional package is installed) runs before the run directory
is created.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, NamedTuple, Protocol

ProgressFn = Callable[[int, dict[str, float]], None]


class Sink(Protocol):
    """`sink(env_steps, metrics)` once per iteration with the grouped metrics, then `close()`."""

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None: ...

    def close(self) -> None: ...


class SinkContext(NamedTuple):
    """What a factory may need to open its sink for one run."""

    run_dir: Path
    record: dict[str, Any]  # the run's config.json content
    run_id: str  # stable across resumes
    purge_step: int | None  # env steps of the checkpoint a resumed run continues from


class Registration(NamedTuple):
    name: str
    help: str
    open: Callable[[SinkContext], Sink]
    check: Callable[[], None] | None  # raises ValueError when the sink cannot be used here


_REGISTRY: dict[str, Registration] = {}
_discovered = False


def register(name: str, help: str, check: Callable[[], None] | None = None) -> Callable:
    """Decorator: registers `open(context) -> Sink` as the `--log` target `name`."""

    def decorate(open_sink: Callable[[SinkContext], Sink]) -> Callable[[SinkContext], Sink]:
        if name in _REGISTRY and _REGISTRY[name].open is not open_sink:
            raise ValueError(f"a metric sink named {name!r} is registered twice")
        _REGISTRY[name] = Registration(name, " ".join(help.split()), open_sink, check)
        return open_sink

    return decorate


def registered() -> dict[str, Registration]:
    """Every registered sink by name (importing the package's modules the first time)."""
    global _discovered
    if not _discovered:
        package = importlib.import_module(__package__)
        for module in pkgutil.iter_modules(package.__path__):
            if not module.name.startswith("_"):
                importlib.import_module(f"{__package__}.{module.name}")
        _discovered = True
    return dict(sorted(_REGISTRY.items()))


def check_log_targets(names: Iterable[str]) -> None:
    """Raises ValueError naming any unknown sink and listing the valid ones."""
    known = registered()
    unknown = sorted(set(names) - set(known))
    if unknown:
        raise ValueError(
            f"--log: unknown target(s) {unknown}; valid: {', '.join(known)} (stdout and "
            "metrics.jsonl are always written), or none"
        )


def check_available(names: Iterable[str]) -> None:
    """Runs each named sink's own check (an optional package installed, …): before the run
    directory is created, so a sink that cannot work here is a bad input, not a dropped sink."""
    check_log_targets(names)
    for name in names:
        check = registered()[name].check
        if check is not None:
            check()


def parse_log_targets(spec: str | Iterable[str]) -> tuple[str, ...]:
    """'tensorboard,wandb' (or a sequence of names; 'none' or '' for neither) → checked names.

    Raises:
      ValueError: an unknown target (the message lists the valid ones).
    """
    names = spec.split(",") if isinstance(spec, str) else list(spec)
    names = [n.strip() for n in names if n.strip() and n.strip() != "none"]
    check_log_targets(names)
    return tuple(dict.fromkeys(names))
