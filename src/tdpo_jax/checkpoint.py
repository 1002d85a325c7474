"""Saving and restoring training state with orbax (the only module that imports orbax).

orbax is imported inside the functions: it pulls in tensorstore, which a run that saves no
checkpoint (`--no-checkpoint`, e.g. on a GPU box with a minimal environment) never needs.
"""

from __future__ import annotations

from pathlib import Path

import jax

from tdpo_jax.iteration import TrainState


def save_train_state(path: str | Path, state: TrainState) -> Path:
    """Writes `state` (the whole pytree: params, explorer, key, counters) to directory `path`."""
    import orbax.checkpoint as ocp

    path = Path(path).absolute()
    with ocp.StandardCheckpointer() as checkpointer:
        checkpointer.save(path, jax.device_get(state), force=True)
    return path


def load_train_state(path: str | Path, like: TrainState) -> TrainState:
    """Restores a state saved by `save_train_state`; `like` gives the structure, shapes, dtypes.

    Raises:
      FileNotFoundError: no checkpoint at `path`.
    """
    import orbax.checkpoint as ocp

    path = Path(path).absolute()
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, like)
    with ocp.StandardCheckpointer() as checkpointer:
        restored = checkpointer.restore(path, abstract)
    return jax.tree.unflatten(jax.tree.structure(like), jax.tree.leaves(restored))
