"""The HPO search space: which TDPO settings are searched, over what domain, in which transform.

Appendix C.10.3's transforms (docs/experiments.md#hyper-parameter-search): every numeric setting is
searched in log space, a discount as log(1/(1−γ)) (the log of its horizon), and a coefficient whose
domain includes 0 as log(c + 1e-5) (the paper's rule for the entropy coefficient, so that 0 stays
reachable). Optuna's log-uniform distributions carry the log: the sampler sees 1/(1−γ) or c + 1e-5
with `log=True`, and `suggest` maps each sample back to the setting.

A dimension is written `NAME=LOW:HIGH` (a range, transformed as above; an integer setting such
as num_pairs gets an integer log range) or `NAME=V1,V2,...` (a categorical choice; hidden_sizes
as `64x64,32x32`, booleans as `true,false`). HParams fields vary per lane of one compiled program;
TDPOConfig fields are static, so the search groups its proposals by their static values.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Literal, NamedTuple

from tdpo_jax.config import HParams, TDPOConfig, for_env

ZERO_OFFSET = 1e-5
"""c + ZERO_OFFSET is searched when a domain starts at 0 (C.10.3's entropy rule)."""

DEFAULT_SEARCHED = (
    "discount",
    "wasserstein_coef",
    "trust_region_radius",
    "cg_damping",
    "init_exploration_std",
    "explorer_lr",
)
"""Searched when no dimension is given: the HParams that set TDPO's step and exploration."""

DEFAULT_SPAN = 10.0
"""The default domain spans this factor either side of the env's value (of 1/(1−γ) for γ)."""

STATIC_FIELDS = tuple(f.name for f in dataclasses.fields(TDPOConfig) if f.name != "horizon")
SEARCHABLE = STATIC_FIELDS + HParams._fields

Kind = Literal["log", "horizon", "log_offset", "int_log", "categorical"]


class Dimension(NamedTuple):
    """One searched setting."""

    name: str  # a TDPOConfig or HParams field
    kind: Kind
    low: float | int | None = None  # range ends, in the setting's own units
    high: float | int | None = None
    choices: tuple[Any, ...] = ()  # categorical values as Optuna stores them (str/int/float/bool)

    @property
    def key(self) -> str:
        """The Optuna parameter name: what the sampler actually searches."""
        if self.kind == "horizon":
            return f"1/(1-{self.name})"
        if self.kind == "log_offset":
            return f"{self.name}+{ZERO_OFFSET:g}"
        return self.name

    @property
    def static(self) -> bool:
        return self.name in STATIC_FIELDS


def to_search(dim: Dimension, value: float) -> float:
    """A setting's value in the sampler's coordinates (before Optuna's log)."""
    if dim.kind == "horizon":
        return 1.0 / (1.0 - value)
    if dim.kind == "log_offset":
        return value + ZERO_OFFSET
    return value


def from_search(dim: Dimension, sample: float) -> float:
    """Inverse of `to_search`."""
    if dim.kind == "horizon":
        return 1.0 - 1.0 / sample
    if dim.kind == "log_offset":
        # sample ≥ low + 1e-5 with low ≥ 0; rounding can leave −1e-21, which means 0.
        return max(sample - ZERO_OFFSET, 0.0)
    return sample


def _field_type(name: str) -> Any:
    cls = TDPOConfig if name in STATIC_FIELDS else HParams
    return typing.get_type_hints(cls)[name]


def decode(name: str, stored: Any) -> Any:
    """A categorical value as Optuna stores it → the setting (hidden_sizes '64x64' → (64, 64))."""
    if name == "hidden_sizes":
        return tuple(int(width) for width in str(stored).split("x"))
    return stored


def encode(name: str, value: Any) -> Any:
    """Inverse of `decode`."""
    if name == "hidden_sizes":
        return "x".join(str(int(width)) for width in value)
    return value


def _parse_choice(name: str, text: str) -> Any:
    hint = _field_type(name)
    if name == "hidden_sizes":
        if not all(part.isdigit() for part in text.split("x")):
            raise ValueError(f"hidden_sizes choice {text!r} is not widths joined by 'x' (64x64)")
        return encode(name, decode(name, text))
    if hint is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"{name} choice {text!r} is not true or false")
        return text.lower() == "true"
    if hint is int:
        return int(text)
    if hint is float:
        return float(text)
    return text  # a Literal, checked against its valid values by `check_space`


def parse_dimension(spec: str) -> Dimension:
    """`NAME=LOW:HIGH` or `NAME=V1,V2,...` → a Dimension (ranges checked, values typed).

    Raises:
      ValueError: malformed spec, unknown or unsearchable name, bad range or value.
    """
    name, sep, domain = spec.partition("=")
    if not sep or not domain:
        raise ValueError(f"--space {spec!r} is not NAME=LOW:HIGH or NAME=V1,V2,...")
    try:
        if name == "horizon":
            raise ValueError("horizon is the episode length the objective scores; not searched")
        if name not in SEARCHABLE:
            raise ValueError(
                f"cannot search {name!r}; searchable settings are {', '.join(SEARCHABLE)}"
            )
        if ":" not in domain:
            choices = tuple(_parse_choice(name, text) for text in domain.split(","))
            if len(set(choices)) < 2:
                raise ValueError("a choice needs two or more distinct values (use --set for one)")
            return Dimension(name, "categorical", choices=choices)
        return _parse_range(name, domain)
    except ValueError as error:
        raise ValueError(f"--space {spec!r}: {error}") from None


def _parse_range(name: str, domain: str) -> Dimension:
    hint = _field_type(name)
    if hint not in (int, float):
        raise ValueError(f"{name} is not numeric; give its choices as V1,V2,...")
    low_text, _, high_text = domain.partition(":")
    low, high = float(low_text), float(high_text)
    if not low < high:
        raise ValueError(f"need LOW < HIGH, got {low:g}:{high:g}")
    if hint is int:
        if low != int(low) or high != int(high) or low < 1:
            raise ValueError(f"{name} is an integer setting: give integers ≥ 1 as LOW:HIGH")
        return Dimension(name, "int_log", int(low), int(high))
    if name == "discount":
        if not 0.0 < low < high < 1.0:
            raise ValueError("a discount range must lie inside (0, 1)")
        return Dimension(name, "horizon", low, high)
    if low < 0.0:
        raise ValueError(f"log-space search needs LOW ≥ 0, got {low:g}")
    return Dimension(name, "log_offset" if low == 0.0 else "log", low, high)


def default_space(base: HParams, fixed: dict[str, Any]) -> list[Dimension]:
    """DEFAULT_SEARCHED (less any fixed setting) over DEFAULT_SPAN either side of `base`."""
    dims = []
    for name in DEFAULT_SEARCHED:
        if name in fixed:
            continue
        center = getattr(base, name)
        if name == "discount":
            horizon = 1.0 / (1.0 - center)
            # a horizon under 2 steps (γ < 0.5) discounts the future away: not worth searching.
            shortest = max(horizon / DEFAULT_SPAN, 2.0)
            high = 1.0 - 1.0 / (DEFAULT_SPAN * horizon)
            dims.append(Dimension(name, "horizon", 1.0 - 1.0 / shortest, high))
        elif center > 0.0:
            dims.append(Dimension(name, "log", center / DEFAULT_SPAN, center * DEFAULT_SPAN))
    return dims


def check_space(dims: list[Dimension], env: Any, fixed: dict[str, Any]) -> None:
    """Every range end and choice must be a valid setting of `env` with the fixed settings.

    Raises:
      ValueError: a dimension repeats, is also fixed, or holds a value `for_env` rejects.
    """
    names = [dim.name for dim in dims]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ValueError(f"settings searched twice: {repeated}")
    both = sorted(set(names) & set(fixed))
    if both:
        raise ValueError(f"settings both searched (--space) and fixed (--set): {both}")
    for dim in dims:
        values = [decode(dim.name, c) for c in dim.choices] or [dim.low, dim.high]
        for value in values:
            try:
                for_env(env, **{**fixed, dim.name: value})
            except (ValueError, TypeError) as error:
                raise ValueError(f"searched {dim.name}: {error}") from None


def suggest(trial: Any, dims: list[Dimension]) -> dict[str, Any]:
    """Asks an Optuna trial for every dimension; returns the settings in their own units."""
    values = {}
    for dim in dims:
        if dim.kind == "categorical":
            values[dim.name] = decode(dim.name, trial.suggest_categorical(dim.key, dim.choices))
        elif dim.kind == "int_log":
            values[dim.name] = trial.suggest_int(dim.key, dim.low, dim.high, log=True)
        else:
            low, high = to_search(dim, dim.low), to_search(dim, dim.high)
            values[dim.name] = from_search(dim, trial.suggest_float(dim.key, low, high, log=True))
    return values


def search_params(dims: list[Dimension], settings: dict[str, Any]) -> dict[str, Any] | None:
    """Optuna parameters (`Dimension.key` → sampler value) of `settings`, or None if outside."""
    params = {}
    for dim in dims:
        value = settings[dim.name]
        if dim.kind == "categorical":
            if encode(dim.name, value) not in dim.choices:
                return None
            params[dim.key] = encode(dim.name, value)
        elif not dim.low <= value <= dim.high:
            return None
        else:
            params[dim.key] = value if dim.kind == "int_log" else to_search(dim, value)
    return params


def describe(dims: list[Dimension]) -> list[str]:
    """One line per dimension: name, domain and the transform searched."""
    lines = []
    for dim in dims:
        if dim.kind == "categorical":
            lines.append(f"{dim.name} ∈ {{{', '.join(map(str, dim.choices))}}}")
            continue
        transform = {
            "log": "log x",
            "horizon": "log 1/(1−γ)",
            "log_offset": f"log(x + {ZERO_OFFSET:g})",
            "int_log": "log x, integer",
        }[dim.kind]
        lines.append(f"{dim.name} ∈ [{dim.low:.6g}, {dim.high:.6g}] searched as {transform}")
    return lines
