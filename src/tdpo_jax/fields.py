"""Type checks of config fields from their annotations: one clear error per bad value.

Used for `TDPOConfig` and for every env's `default_config()` dataclass, so a value of the wrong
type (`episode_length=2.5`, `dt='abc'`, `reward=3`) or a non-finite float (`dt=inf`) is caught
where it is given, with the field's name, the value and what would be valid. Range checks (dt > 0,
0 < γ < 1, …) are each config's own; this module knows only types.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from typing import Any

import numpy as np


def describe(hint: Any) -> str:
    """What a value of type `hint` is, in words."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " or ".join("None" if a is type(None) else describe(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a sequence of {describe(args[0]).removeprefix('a ').removeprefix('an ')}s"
        return f"a sequence of {len(args)} ({', '.join(describe(a) for a in args)})"
    return {
        bool: "True or False",
        int: "an integer",
        float: "a finite number",
        str: "a string",
    }.get(hint, getattr(hint, "__name__", str(hint)))


def check_value(name: str, value: Any, hint: Any) -> Any:
    """`value` checked against `hint` and converted (int → float, list → tuple).

    Raises:
      ValueError: `invalid <name>=<value>; valid: <what>`.
    """
    checked = _convert(value, hint)
    if checked is _BAD:
        raise ValueError(f"invalid {name}={value!r}; valid: {describe(hint)}")
    return checked


_BAD = object()


def _convert(value: Any, hint: Any) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Literal:
        return value if any(value == a and type(value) is type(a) for a in args) else _BAD
    if origin in (typing.Union, types.UnionType):
        for option in args:
            if option is type(None):
                if value is None:
                    return None
                continue
            converted = _convert(value, option)
            if converted is not _BAD:
                return converted
        return _BAD
    if origin is tuple:
        return _convert_tuple(value, args)
    if hint is bool:
        return bool(value) if isinstance(value, bool | np.bool_) else _BAD
    if hint is int:
        ok = isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)
        return int(value) if ok else _BAD
    if hint is float:
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
        return float(value) if ok and math.isfinite(value) else _BAD
    if hint is str:
        return value if isinstance(value, str) else _BAD
    return value  # a type this module does not know: the config's own __post_init__ decides


def _convert_tuple(value: Any, args: tuple) -> Any:
    if not isinstance(value, tuple | list):
        return _BAD
    if len(args) == 2 and args[1] is Ellipsis:
        items = [_convert(v, args[0]) for v in value]
    elif len(value) != len(args):
        return _BAD
    else:
        items = [_convert(v, a) for v, a in zip(value, args, strict=True)]
    return _BAD if any(i is _BAD for i in items) else tuple(items)


SEED_LIMIT = 2**32
"""Seeds are 0 … 2**32 − 1: `jax.random.PRNGKey` takes a seed modulo 2**32 in float32, so a
larger one would silently repeat a smaller one (2**32 gives seed 0's numbers), and a negative one
a large one."""


def check_seed(value: Any, name: str = "seed") -> int:
    """`value` as a seed, checked.

    Raises:
      ValueError: `invalid <name>=<value>; valid: an integer 0 ≤ <name> < 2**32`.
    """
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)
    if not ok or not 0 <= value < SEED_LIMIT:
        raise ValueError(
            f"invalid {name}={value!r}; valid: an integer 0 ≤ {name} < 2**32 (= {SEED_LIMIT})"
        )
    return int(value)


def check_dataclass(config: Any) -> Any:
    """`config` with every field checked against its annotation and converted.

    Raises:
      ValueError: naming the first field whose value has the wrong type.
    """
    hints = typing.get_type_hints(type(config))
    values = {
        f.name: check_value(f.name, getattr(config, f.name), hints[f.name])
        for f in dataclasses.fields(config)
    }
    changed = {k: v for k, v in values.items() if v is not getattr(config, k)}
    return dataclasses.replace(config, **changed) if changed else config


def check_ranges(config: Any, ranges: dict[str, tuple[Any, str]]) -> None:
    """Raises ValueError for the first field `f` of `ranges` whose check `ranges[f][0](value)`
    fails; `ranges[f][1]` says what is valid."""
    for name, (ok, valid) in ranges.items():
        value = getattr(config, name)
        if not ok(value):
            raise ValueError(f"invalid {name}={value!r}; valid: {valid}")
