"""What every tdpo_jax environment shares: config overrides and the TDPO defaults it carries.

Environments are Brax envs (`brax.envs.base.Env`): pure `reset(key) -> State` and
`step(state, action) -> State`. Every random draw is made in `reset` and stored in the state, so
calling `reset` with the same key replays the same episode; paired DeVine rollouts rely on this.

Each of our env classes has
  * `default_config()`: a frozen dataclass of the env's own settings (dt, limits, reward targets);
  * `tdpo_defaults`: a dict of TDPO settings for this env, keyed by the field names of
    `tdpo_jax.TDPOConfig` / `tdpo_jax.HParams` (e.g. `horizon`, `discount`, `wasserstein_coef`),
    derived with the appendix C.9 rule (see `scaled_tdpo_defaults`).
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable
from typing import Any, NamedTuple

from tdpo_jax.fields import check_value


def override_config(config: Any, overrides: dict[str, Any], env_name: str = "env") -> Any:
    """Returns `config` with `overrides` applied; an unknown field or a value of the wrong type
    raises a ValueError naming it (ranges: `tdpo_jax.envs.validation`)."""
    valid = [f.name for f in dataclasses.fields(config)]
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for {env_name}; valid options are: {', '.join(valid)}"
        )
    hints = typing.get_type_hints(type(config))
    try:  # before the config's own __post_init__ meets a value of the wrong type
        overrides = {k: check_value(k, v, hints[k]) for k, v in overrides.items()}
    except ValueError as error:
        raise ValueError(f"env {env_name}: {error}") from None
    return dataclasses.replace(config, **overrides)


def scaled_tdpo_defaults(action_scale: float, reward_scale: float) -> dict[str, float]:
    """TDPO coefficients for an env from its action and reward scales (appendix C.9).

    The reference leg uses act_x = β = 45 N·m and rew_x = α = 75 and sets
    C₂ = 100·α/β², max_w = 1000·β and σ₀ = 0.1·β (reference train.py:56-62). C.9 shows that
    rescaling actions by β and rewards by α maps C → α/β²·C, δ_max → β·δ_max and σ_q → β·σ_q, so
    the same constants carry over to any env once its β (the action scale) and α (the per-step
    reward gap between a null and a good policy) are named.
    """
    return {
        "wasserstein_coef": 100.0 * reward_scale / action_scale**2,
        "trust_region_radius": 1000.0 * action_scale,
        "init_exploration_std": 0.1 * action_scale,
    }


class LaneModel(NamedTuple):
    """An env in lane form, for the fused rollout kernel (`tdpo_jax.rollout_kernel`).

    The kernel holds a block of lanes (episodes) in registers and steps them all at once, so the
    env's state there is a pytree whose every leaf is a [B] vector of one scalar per lane (a
    small vector of the Brax state becomes a tuple of such leaves): the Pallas Triton backend
    computes only on power-of-2 shapes and has no small-vector concatenation or gather. Envs
    that provide `lane_model()` run in the kernel; the others keep the `lax.scan` rollout.

    Fields:
      to_lanes: one lane's reset `State` → the lane state, a pytree of [] arrays (vmapped over
        the lanes outside the kernel; integer and boolean leaves keep their dtype).
      step: (lane state, action: tuple of act [B] arrays, inner time t [] int32, tables) →
        (lane state, observation: tuple of obs [B] arrays, reward [B], done [B]); the same
        transition as the env's `step`, written on [B] leaves with elementwise ops only.
      tables: constant arrays that `step` indexes with per-lane integer vectors (`table[i, j]`:
        inside the kernel a Pallas ref, outside a jax.Array: the same expression serves both).
      gpu_default: whether `rollout="auto"` runs this env in the kernel on a GPU. Set only where a
        GPU measurement found the kernel faster than the scan (BENCHMARKS.md): being able to run
        in the kernel does not make an env faster there.
    """

    to_lanes: Callable[[Any], Any]
    step: Callable[[Any, tuple, Any, tuple], tuple[Any, tuple, Any, Any]]
    tables: tuple = ()
    gpu_default: bool = False
