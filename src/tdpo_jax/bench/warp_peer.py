"""The bench's MuJoCo Warp rows: the leg's model stepped by MuJoCo Warp, the peer a user would
pick for a fast GPU MuJoCo, beside the scan and the kernel in the raw section (issue 16 item 3).

MuJoCo Warp (`mujoco_warp`, on NVIDIA Warp) is MuJoCo's own GPU implementation. MJX can call it
(`mjx.put_model(impl="warp")`), but MJX vendors a copy of it that must match the C library's
version exactly, and our MJX is pinned below the C library for its private modules
(pyproject.toml); so the rows call `mujoco_warp` directly, as its own benchmark
(`mjwarp-testspeed`) does. Install it with the optional extra: `pip install -e ".[warp]"`.

What a row measures: `mujoco_warp.step` of the MjModel that the env's MJX physics runs
(`envs/leg/mjx_physics.load_mj_model`: timestep, the ground pair's contact parameters, the
solver budget of the bench's solver setting), on `lanes` worlds, `physics_per_inner ×
inner_per_outer` physics steps per env step captured as one CUDA graph (on a GPU; launched
directly on a CPU) and launched `steps` times back to back before one synchronisation, after
`settle_steps` untimed env steps. The worlds start from the env's own reset states and run with
zero motor torque (the leg falls, lands and lies in ground contact, so the contact solver works
from the landing on). Only the physics: no policy, motor model, delays, sensor noise or reward,
which the scan and kernel rows include; a Warp row is a floor for a Warp-based leg env, not the
same work (docs/performance.md#mujoco-warp). MuJoCo Warp computes in float32 and exits its
solver early at the model's tolerance, as MuJoCo does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from types import ModuleType
from typing import Any

import jax
import mujoco
import numpy as np

from tdpo_jax import envs
from tdpo_jax.bench.rows import raw_row

INSTALL_HINT = "pip install -e '.[warp]' (mujoco-warp and warp-lang)"


def available() -> bool:
    """Whether MuJoCo Warp imports here."""
    try:
        _modules()
    except ImportError:
        return False
    return True


def supports(env_name: str, overrides: dict[str, Any]) -> bool:
    """Whether env `env_name` has a MuJoCo model for Warp to step (the leg family)."""
    return isinstance(getattr(envs.make(env_name, **overrides), "mj_model", None), mujoco.MjModel)


def warp_device_name() -> str:
    """The Warp device of JAX's default device: the same card ("cuda:<id>"), or "cpu"."""
    device = jax.devices()[0]
    return "cpu" if device.platform == "cpu" else f"cuda:{device.id}"


def raw_warp(
    env_name: str, overrides: dict, lanes: int, steps: int, repeats: int, settle_steps: int = 0
) -> dict:
    """One raw row of MuJoCo Warp stepping env `env_name`'s model (module docstring).

    Returns the bench's raw row (env_steps_per_s, step_latency_us per env step, compile_s = Warp's
    kernel build or load and the graph capture, with the first launch) plus the physics steps per
    env step and the Warp device.

    Raises:
      ImportError: MuJoCo Warp is not installed (the message says how to install it).
      ValueError: the env has no MuJoCo model.
      RuntimeError: a world overflowed Warp's contact or constraint buffers (the row would
        time a wrong simulation).
    """
    wp, mjw = _modules()
    if not supports(env_name, overrides):
        raise ValueError(f"env {env_name!r} has no MuJoCo model for MuJoCo Warp to step")
    env = envs.make(env_name, **{**overrides, "physics": "mjx"})  # its reset states are mjx.Data
    model, config = env.mj_model, env.config
    physics_per_env_step = config.inner_per_outer * config.physics_per_inner
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), lanes))
    device = wp.get_device(warp_device_name())
    with wp.ScopedDevice(device):
        start = time.perf_counter()
        m = mjw.put_model(model)
        d = mjw.make_data(model, nworld=lanes)
        d.qpos.assign(np.asarray(states.pipeline_state.data.qpos, np.float32))
        d.qvel.assign(np.asarray(states.pipeline_state.data.qvel, np.float32))
        mjw.forward(m, d)
        env_step = _captured(
            wp, device, lambda: [mjw.step(m, d) for _ in range(physics_per_env_step)]
        )
        env_step()
        wp.synchronize_device(device)
        compile_s = time.perf_counter() - start

        def run(count: int) -> float:
            start = time.perf_counter()
            for _ in range(count):
                env_step()
            wp.synchronize_device(device)
            return time.perf_counter() - start

        run(settle_steps)
        run_s = float(np.median([run(steps) for _ in range(repeats)]))
        overflow = int(np.count_nonzero(d.overflow.numpy()))
    if overflow:
        raise RuntimeError(f"MuJoCo Warp overflowed its buffers in {overflow} of {lanes} worlds")
    return raw_row(env_name, lanes, steps, settle_steps, compile_s, run_s) | {
        "physics_steps_per_env_step": physics_per_env_step,
        "warp_device": str(device),
        "physics_only": True,
    }


def _captured(wp: ModuleType, device: Any, step: Callable[[], Any]) -> Callable[[], Any]:
    """`step` as one CUDA graph launch on a GPU (no per-kernel launch cost from Python, as
    mjwarp-testspeed runs it), or `step` itself on a CPU, where Warp has no graphs."""
    if not device.is_cuda:
        return step
    with wp.ScopedCapture(device) as capture:
        step()
    graph = capture.graph
    return lambda: wp.capture_launch(graph)


def _modules() -> tuple[ModuleType, ModuleType]:
    """(warp, mujoco_warp), or an ImportError that says how to install them."""
    try:
        import mujoco_warp
        import warp
    except ImportError as error:
        raise ImportError(f"MuJoCo Warp is not installed ({error}); {INSTALL_HINT}") from error
    # its per-module "load on device" lines would drown the bench's own
    warp.config.log_level = warp.LOG_WARNING
    return warp, mujoco_warp
