"""What resuming a run needs: the settings it may not change, and its latest readable checkpoint."""

from __future__ import annotations

import json
import typing
from collections.abc import Callable
from typing import Any

import jax
from brax.envs.base import Env

from tdpo_jax.config import HParams, TDPOConfig
from tdpo_jax.fields import check_value
from tdpo_jax.iteration import TrainState, init_train_state
from tdpo_jax.policy import check_finite

_HINTS = {**typing.get_type_hints(TDPOConfig), **{name: float for name in HParams._fields}}


def config_changes(record: dict[str, Any], given: dict[str, Any]) -> list[str]:
    """'name: the run has X, this command gives Y' for every given setting that differs from
    the run's saved config.json `record` (env, seed, env_options, TDPO fields)."""
    saved = {
        "env": record["env"],
        "seed": record["seed"],
        "env_options": record.get("env_options", {}),
        **record["config"],
        **record["hparams"],
    }
    changes = []
    for name, value in given.items():
        before = saved.get(name)
        if name in _HINTS:
            value = check_value(name, value, _HINTS[name])
            before = check_value(name, before, _HINTS[name]) if before is not None else None
        if _as_json(value) != _as_json(before):  # config.json holds tuples as lists
            changes.append(f"{name}: the run has {before!r}, this command gives {value!r}")
    return changes


def _as_json(value: Any) -> Any:
    return json.loads(json.dumps(value))


def latest_checkpoint(
    checkpoints: Any,
    env: Env,
    config: TDPOConfig,
    hparams: HParams,
    seed: int,
    log: Callable[[str], None] = print,
) -> tuple[TrainState | None, dict[str, Any]]:
    """(state, record) of the newest checkpoint that reads back whole and finite, trying older
    ones if it does not; (None, {}) if there is none (the run restarts from its seed).

    Raises:
      ValueError: there are checkpoints but none can be read.
    """
    if checkpoints is not None and not checkpoints.steps():
        others = [p.name for p in checkpoints.directory.iterdir() if "tmp" not in p.name]
        if others:  # e.g. a single final state saved by an older tdpo_jax
            raise ValueError(
                f"{checkpoints.directory} holds {sorted(others)[:4]} but no checkpoint steps: "
                "the run cannot be resumed; start it again with --overwrite"
            )
    if checkpoints is None or not checkpoints.steps():
        log("no checkpoint to resume from: the run starts again from iteration 0")
        return None, {}
    like = init_train_state(env, config, jax.random.PRNGKey(seed), hparams)
    for step in reversed(checkpoints.steps()):
        try:
            state, record = checkpoints.restore(step, like)
            check_finite(state.params, f"checkpoint {step}")
        except ValueError as error:
            log(f"skipping checkpoint {step}: {error}")
            continue
        return state, record
    raise ValueError(
        f"none of the checkpoints {checkpoints.steps()} in {checkpoints.directory} can be read, "
        "so the run cannot be resumed (its metrics stay as they are); start it again with "
        "--overwrite"
    )
