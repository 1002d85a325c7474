"""`--log wandb`: Weights & Biases logging (`pip install wandb`; project from WANDB_PROJECT)."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Any

from tdpo_jax.train.sinks.registry import SinkContext, register


class WandbSink:
    """Weights & Biases logging (imported only when this sink is made)."""

    def __init__(self, run_dir: str | Path, config: dict[str, Any], run_id: str) -> None:
        try:
            import wandb
        except ImportError:
            raise ValueError("--log wandb needs the wandb package: pip install wandb") from None
        self.run = wandb.init(
            project=os.environ.get("WANDB_PROJECT", "tdpo_jax"),
            dir=str(run_dir),
            config=config,
            id=run_id,
            resume="allow",
        )

    def __call__(self, env_steps: int, metrics: dict[str, float]) -> None:
        self.run.log({k: v for k, v in metrics.items() if k != "time/chunk_end"}, step=env_steps)

    def close(self) -> None:
        self.run.finish()


def check_installed() -> None:
    if importlib.util.find_spec("wandb") is None:
        raise ValueError("--log wandb needs the wandb package: pip install wandb")


@register("wandb", "Weights & Biases (pip install wandb; project from WANDB_PROJECT), files "
          "in <run_dir>/wandb", check=check_installed)  # fmt: skip
def open_wandb(context: SinkContext) -> WandbSink:
    directory = context.run_dir / "wandb"
    directory.mkdir(exist_ok=True)
    return WandbSink(directory, context.record, context.run_id)
