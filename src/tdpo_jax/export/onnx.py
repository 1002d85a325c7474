"""A policy as an ONNX model, exported from `policy.apply_policy` itself by jax2onnx.

jax2onnx traces the same JAX function that training and evaluation run, so the graph is not a
hand translation of the network. The model has one input `obs` [B, obs_size] (B dynamic) and one
output `action` [B, action_size], both float32, weights as initializers.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp

from tdpo_jax.export.c import check_name
from tdpo_jax.policy import Params, apply_policy, policy_shapes


def to_onnx_model(params: Params, name: str = "tdpo_policy"):
    """The onnx.ModelProto of μ_θ in float32.

    Raises:
      ImportError: jax2onnx (the [export] extra) is not installed.
    """
    try:
        from jax2onnx import to_onnx
    except ImportError as error:
        raise ImportError("ONNX export needs jax2onnx: pip install 'tdpo-jax[export]'") from error
    check_name(name)
    params32 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), params)
    obs_size, _, _ = policy_shapes(params32)
    return to_onnx(
        lambda obs: apply_policy(params32, obs),
        [("B", obs_size)],
        model_name=name,
        input_names=["obs"],
        output_names=["action"],
    )


def write_onnx(params: Params, out_dir: str | Path, name: str = "tdpo_policy") -> list[Path]:
    """Writes NAME.onnx into `out_dir`; returns its path in a list."""
    import onnx

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.onnx"
    model = to_onnx_model(params, name)
    onnx.checker.check_model(model)
    onnx.save(model, path)
    return [path]
