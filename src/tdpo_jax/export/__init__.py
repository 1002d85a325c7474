"""A trained policy for use outside Python: dependency-free C99 or ONNX.

    python -m tdpo_jax.export --policy runs/…/policy.npz --format c --out build/policy
    python -m tdpo_jax.export --policy experiments/reference_agents/leg_4khz_step39997440000.npz \\
        --format onnx --out build/onnx

Any policy file `tdpo_jax.policy.load_policy` reads (ours from a run directory, or a reference
agent): an MLP of any depth and widths. After writing, the export is run outside Python (C:
compiled with the system compiler; ONNX: onnxruntime) and its actions are compared with
`apply_policy` on random observations (`export.check`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from tdpo_jax.export.c import write_c
from tdpo_jax.export.onnx import write_onnx
from tdpo_jax.policy import Params

Format = Literal["c", "onnx"]


def export_policy(params: Params, fmt: Format, out_dir: str | Path, name: str) -> list[Path]:
    """Writes the export of `params` into `out_dir`; returns the files written.

    Raises:
      ValueError: an unknown format, or a name that is not a C identifier.
    """
    if fmt == "c":
        return write_c(params, out_dir, name)
    if fmt == "onnx":
        return write_onnx(params, out_dir, name)
    raise ValueError(f"unknown export format {fmt!r}; valid: 'c', 'onnx'")
