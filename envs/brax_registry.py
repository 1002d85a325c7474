"""Our env names in Brax's own registry, as `BRAX_PREFIX + name` (e.g. "tdpo_jax/leg").

`brax.envs.get_environment("tdpo_jax/leg", **overrides)` and `brax.envs.create(...)` then build
`tdpo_jax.envs.make("leg", **overrides)`, so Brax's learners and wrappers find our envs by name.
Brax's own names are bare Python identifiers ("ant", "inverted_pendulum"), so a name with a "/"
cannot clash with them; a clash with another package's entry raises instead of replacing it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import brax.envs
import jax
from brax.envs.base import Env, State, Wrapper

BRAX_PREFIX = "tdpo_jax/"


class KeepMetricKeys(Wrapper):
    """One of our envs as Brax's training wrappers expect an env: `step` keeps every metric key
    of the state it is given.

    Brax's EvalWrapper adds "reward" to `state.metrics` after reset, and EpisodeWrapper runs
    `step` in a `lax.scan`, whose carry must keep its structure. Brax's own envs update
    `state.metrics` in place; ours return the metrics of the step they took, so keys added by
    a wrapper are carried over here (their values are the wrapper's to refresh).
    """

    def step(self, state: State, action: jax.Array) -> State:
        stepped = self.env.step(state, action)
        return stepped.replace(metrics={**state.metrics, **stepped.metrics})


class _BraxEntry:
    """What Brax's registry holds for one name: called with get_environment's keyword
    arguments, which are our config overrides."""

    def __init__(self, name: str, make: Callable[..., Env]):
        self.name, self._make = name, make

    def __call__(self, **overrides: Any) -> Env:
        return KeepMetricKeys(self._make(self.name, **overrides))

    def __repr__(self) -> str:
        return f"tdpo_jax.envs.make({self.name!r}, ...)"


def register_with_brax(name: str, make: Callable[..., Env]) -> None:
    """Registers `make(name, **overrides)` with Brax as `BRAX_PREFIX + name`.

    Raises:
      ValueError: Brax already has that name from elsewhere (an entry of ours, e.g. from a
        reload of this package, is replaced).
    """
    brax_name = BRAX_PREFIX + name
    # brax.envs has no public lookup that does not build the env; its registry is this dict.
    existing = getattr(brax.envs, "_envs", {}).get(brax_name)
    if existing is not None and type(existing).__qualname__ != _BraxEntry.__qualname__:
        raise ValueError(f"Brax already has an environment named {brax_name!r}: {existing!r}")
    brax.envs.register_environment(brax_name, _BraxEntry(name, make))
