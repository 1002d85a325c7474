"""Name registry of tdpo_jax environments: `make(name, **overrides)` and `registered()`.

Entries point at their class lazily ("module:Class"), so listing names imports no env module (the
leg's model is loaded on `make`); MuJoCo itself is imported with `tdpo_jax`, since
`brax.envs.base` imports it.
A registered name is a class plus the config fields that make it that variant; user overrides
are applied on top and validated against the class's `default_config()`. Every name is also
registered with Brax's registry as "tdpo_jax/<name>" (`brax_registry`).
"""

from __future__ import annotations

import importlib
from typing import Any

from brax.envs.base import Env

from tdpo_jax.envs.base import override_config
from tdpo_jax.envs.brax_registry import register_with_brax
from tdpo_jax.envs.validation import validate_env_config

_REGISTRY: dict[str, tuple[str, dict[str, Any]]] = {}


def register(name: str, target: str, **variant: Any) -> None:
    """Registers `name` as the class at `target` ("module:Class") with config fields `variant`,
    here and in Brax's registry as "tdpo_jax/<name>"."""
    if name in _REGISTRY:
        raise ValueError(f"environment {name!r} is already registered")
    register_with_brax(name, make)
    _REGISTRY[name] = (target, variant)


def registered() -> list[str]:
    """Names accepted by `make`, sorted."""
    return sorted(_REGISTRY)


def env_class(name: str) -> type:
    """The class behind a registered name (imports its module)."""
    _check_name(name)
    module, _, cls = _REGISTRY[name][0].partition(":")
    return getattr(importlib.import_module(module), cls)


def make(name: str, **overrides: Any) -> Env:
    """Builds the registered env `name`, with config fields replaced by `overrides`.

    Raises:
      ValueError: unknown name (the message lists the registered ones), unknown override (the
        message lists the env's config fields), or a value of the wrong type or out of range
        (`tdpo_jax.envs.validation`).
    """
    cls = env_class(name)
    variant = _REGISTRY[name][1]
    config = override_config(cls.default_config(), {**variant, **overrides}, env_name=name)
    return cls(validate_env_config(config, env_name=name))


def _check_name(name: str) -> None:
    if name not in _REGISTRY:
        raise ValueError(
            f"unknown environment {name!r}; registered environments are: {', '.join(registered())}"
        )
