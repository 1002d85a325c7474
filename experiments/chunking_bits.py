"""Does cutting a run into chunks differently change any bit? (What exact resume relies on.)

`fit` runs jitted chunks of K iterations; a resumed run may cut the remaining iterations into other
chunks than the uninterrupted one did. On CPU the final TrainState is bit-identical for every
chunking (tests/runs/test_runs.py); this script checks it on any device, for any env:

    python experiments/chunking_bits.py --env leg_100hz --iterations 8 --num-pairs 64 --json o.json

It trains the same seed with every chunk size in --chunks (and once sized by wall time) and
prints, per chunking, whether the final state equals the first chunking's bit for bit, and the
largest absolute difference of the parameters otherwise.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np
import tyro

from tdpo_jax import envs
from tdpo_jax.config import for_env
from tdpo_jax.train import fit


@dataclasses.dataclass
class Args:
    env: str = "pendulum"
    """A registered env name."""
    iterations: int = 8
    """Iterations of each run."""
    chunks: tuple[int, ...] = (1, 2, 8)
    """Fixed chunk sizes to compare (0 stands for sizing by wall time)."""
    num_pairs: int | None = None
    """DeVine pairs (default: the env's)."""
    horizon: int | None = None
    """Horizon (default: the env's)."""
    seed: int = 0
    json: Path | None = None
    """Write the table as JSON here."""


def main(args: Args) -> list[dict]:
    env = envs.make(args.env)
    overrides = {k: v for k, v in (("num_pairs", args.num_pairs), ("horizon", args.horizon))
                 if v is not None}  # fmt: skip
    config, hparams = for_env(env, **overrides)
    finals = []
    for size in args.chunks:
        state, _ = fit(env, config, hparams, jax.random.PRNGKey(args.seed), args.iterations,
                       chunk_size=size or None, log=lambda _: None)  # fmt: skip
        finals.append((size, jax.device_get(state)))
    first = jax.tree.leaves(finals[0][1])
    rows = []
    for size, state in finals:
        leaves = jax.tree.leaves(state)
        same = all(np.array_equal(a, b) for a, b in zip(first, leaves, strict=True))
        diff = max(float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))
                   for a, b in zip(jax.tree.leaves(finals[0][1].params),
                                   jax.tree.leaves(state.params), strict=True))  # fmt: skip
        rows.append({"chunk": size or "wall time", "bit_identical": same, "max_param_diff": diff})
        print(f"chunk {str(size or 'wall time'):>9}: bit-identical {same}, max |Δθ| {diff:.3g}")
    device = jax.devices()[0]
    result = {"env": args.env, "device": f"{device.platform}:{device.device_kind}", "rows": rows}
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))
    return rows


if __name__ == "__main__":
    main(tyro.cli(Args))
