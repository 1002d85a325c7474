"""See a policy act: `python -m tdpo_jax.render --env leg --policy F --out leg.mp4 --strip s.png`.

The leg is dropped from 0.7 m in the reference's fixed posture (the initial state of its "easy"
builds, bench/trainer.py:250-262: θ_hip = −50°, θ_knee = −100°, at rest) and the policy catches
it, as the paper's hardware figure shows. One greedy episode is recorded (`record_episode`),
subsampled to the video's frame rate and drawn either

* by matplotlib (`tdpo_jax.render.drawing`, the default): a planar drawing of the rail, slider,
  thigh, shank, ground and ground force, from the recorded signals only, on any machine; or
* by MuJoCo's own renderer (`--renderer mujoco`, the leg only): `mujoco.Renderer` on the env's
  MjModel, which needs an OpenGL backend: `MUJOCO_GL=egl` on a GPU machine (or `osmesa`).

The pendulum envs are drawn too (a rod on its pivot). Frames and files: `tdpo_jax.render.video`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import numpy as np
from brax.envs.base import Env, State
from matplotlib.backends.backend_agg import FigureCanvasAgg

from tdpo_jax.baselines.saved_policy import PolicyTransformEnv, squash_action
from tdpo_jax.policy import Params
from tdpo_jax.render.drawing import Episode, leg_geometry, leg_points
from tdpo_jax.render.video import (
    check_video,
    drawn_frames,
    frame_indices,
    mujoco_frames,
    save_strip,
    strip_times,
    write_video,
)
from tdpo_jax.rollout import record_trajectory

# What the leg's drawing reads of envs/leg/env.py's PHYSICS_METRICS (knee_z, foot_x, foot_z check
# the drawing's kinematics, and give the strip its foot trace).
LEG_SIGNALS = ("hip_z", "theta_hip", "theta_knee", "ground_force", "knee_z", "foot_x", "foot_z")
DROP_HEIGHT = 0.7  # m, hip height of the drop
DROP_THETA_HIP, DROP_THETA_KNEE = -0.8726, -1.7453  # rad, the reference's fixed posture
# Default video rates, highest first: each divides 100, as GIF frame delays need.
FRAME_RATES = (50, 25, 20, 10, 5, 4, 2, 1)


def is_leg(env_cls: type) -> bool:
    """Whether a registered env class is the leg (its config has the slider's initial state)."""
    return hasattr(env_cls.default_config(), "pos_slider_init")


def drop_overrides(height: float = DROP_HEIGHT) -> dict[str, Any]:
    """Leg config overrides that fix the initial state: the drop from `height` (hip, m) at rest
    in the reference's fixed posture."""
    return {
        "pos_slider_init": (height, height),
        "theta_hip_init": (DROP_THETA_HIP, DROP_THETA_HIP),
        "theta_knee_init": (DROP_THETA_KNEE, DROP_THETA_KNEE),
        "vel_slider_init": (0.0, 0.0),
        "omega_hip_init": (0.0, 0.0),
        "omega_knee_init": (0.0, 0.0),
    }


def episode_kind(env: Env) -> str:
    """'leg' (metrics hold the leg's PHYSICS_METRICS) or 'pendulum' (state holds θ)."""
    state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    if set(LEG_SIGNALS) <= set(state.metrics):
        return "leg"
    if hasattr(state.pipeline_state, "theta") and hasattr(getattr(env, "config", None), "l"):
        return "pendulum"
    raise ValueError(
        f"cannot draw {type(env).__name__}: drawn are the leg envs (metrics "
        f"{', '.join(LEG_SIGNALS)}) and the pendulum envs (state.pipeline_state.theta)"
    )


def record_episode(env: Env, params: Params, key: jax.Array, horizon: int) -> Episode:
    """One greedy episode from `env.reset(key)`, `horizon` steps, as the drawings read it.

    Leg: the metrics of step k describe the state s that its last inner step acted on, at
    time ((k+1)·n − 1)/inner_rate for n inner steps per action (k/4000 s at 4 kHz).
    Pendulum: θ_k before action k (θ_0 from reset) and that action (the commanded torque), at
    time k·dt.
    """
    kind = episode_kind(env)
    keep = _leg_signals if kind == "leg" else _pendulum_angle
    kept, actions = jax.jit(lambda k: record_trajectory(env, params, k, horizon, keep=keep))(key)
    signals = {name: np.asarray(value, np.float64) for name, value in kept.items()}
    steps = np.arange(horizon)
    if kind == "leg":
        cfg = env.config
        time = ((steps + 1) * cfg.inner_per_outer - 1) / cfg.inner_rate
        return Episode("leg", time, signals, leg_geometry(env.mj_model))
    theta0 = np.asarray(env.reset(key).pipeline_state.theta, np.float64)
    theta = np.concatenate([[theta0], signals["theta"][:-1]])
    if isinstance(env, PolicyTransformEnv):  # a baseline's raw output, as the env applies it
        actions = squash_action(env.transform, actions)
    torque = np.asarray(actions, np.float64)[:, 0]
    return Episode("pendulum", steps * env.config.dt, {"theta": theta, "torque": torque},
                   env.config.l)  # fmt: skip


def _leg_signals(state: State) -> dict[str, jax.Array]:
    return {name: state.metrics[name] for name in LEG_SIGNALS}


def _pendulum_angle(state: State) -> dict[str, jax.Array]:
    return {"theta": state.pipeline_state.theta}


def control_rate(env: Env) -> float:
    """Recorded states (actions) per simulated second: the leg's outer rate, else 1/dt."""
    cfg = env.config
    return float(cfg.outer_rate) if hasattr(cfg, "outer_rate") else 1.0 / cfg.dt


def render(
    env: Env,
    params: Params,
    key: jax.Array,
    horizon: int,
    out: Path | None = None,
    strip: Path | None = None,
    *,
    fps: int | None = None,
    slowdown: float = 1.0,
    size: tuple[int, int] = (480, 480),
    renderer: str = "matplotlib",
    times: tuple[float, ...] = (),
) -> dict[str, Any]:
    """Records one greedy episode and writes its video (`out`) and/or frame strip (`strip`).

    Args:
      env, params, key, horizon: the episode (`record_episode`).
      out: .mp4 or .gif; strip: an image file (its suffix picks the format, e.g. .png).
      fps: video frames per second (default: the highest of FRAME_RATES that the recorded
        rate allows at this `slowdown`); slowdown: 2 plays at half speed.
      size: (width, height) in pixels, even. renderer: 'matplotlib' or 'mujoco' (leg only).
      times: the strip's times in s (default: 8 evenly spaced over the episode).
    Returns:
      A summary (paths, frames, fps, the episode's kind and duration).
    """
    rate = control_rate(env)
    if fps is None:
        fps = next((f for f in FRAME_RATES if f * slowdown <= rate), FRAME_RATES[-1])
    _check_outputs(env, out, strip, fps, slowdown, size, renderer, rate)  # before the rollout
    width, height = size
    episode = record_episode(env, params, key, horizon)
    check_finite_episode(episode)
    summary: dict[str, Any] = {"kind": episode.kind, "duration_s": float(episode.time[-1])}
    if out is not None:
        indices = frame_indices(episode.time, fps, slowdown)
        frames = (
            drawn_frames(episode, indices, width, height)
            if renderer == "matplotlib"
            else mujoco_frames(env.mj_model, episode, indices, width, height)
        )
        write_video(frames, out, fps)
        summary.update(video=str(out), frames=len(indices), fps=fps, slowdown=slowdown)
    if strip is not None:
        save_strip(episode, times or strip_times(episode.time), strip)
        summary["strip"] = str(strip)
    return summary


def _check_outputs(
    env: Env,
    out: Path | None,
    strip: Path | None,
    fps: int,
    slowdown: float,
    size: tuple[int, int],
    renderer: str,
    rate: float,
) -> None:
    if out is not None:
        check_video(out, fps, slowdown, recorded_rate=rate)
    if strip is not None and strip.suffix[1:] not in FigureCanvasAgg.get_supported_filetypes():
        formats = ", ".join(sorted(FigureCanvasAgg.get_supported_filetypes()))
        raise ValueError(f"--strip {str(strip)!r}: the suffix must be one of {formats}")
    if min(size) < 64 or size[0] % 2 or size[1] % 2:
        raise ValueError(f"--width {size[0]} and --height {size[1]} must be even and ≥ 64")
    if renderer not in ("matplotlib", "mujoco"):
        raise ValueError(f"--renderer must be 'matplotlib' or 'mujoco', got {renderer!r}")
    if renderer == "mujoco" and not hasattr(env, "mj_model"):
        raise ValueError(
            f"--renderer mujoco needs an env with an MjModel (the leg), not {type(env).__name__}"
        )


def check_finite_episode(episode: Episode) -> None:
    """Raises ValueError if a recorded signal is NaN or inf (the simulation diverged): such an
    episode is not drawn, since no frame after it would show what happened."""
    for name, values in episode.signals.items():
        bad = ~np.isfinite(np.asarray(values, np.float64))
        if bad.any():
            step = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"the simulation diverged: {name} is not finite from step {step} "
                f"(t = {episode.time[step]:.4g} s); nothing was drawn"
            )


def check_drop(env: Env, height: float) -> None:
    """The fixed posture at `height` must start with the whole leg above the ground."""
    _, knee, foot = leg_points(
        leg_geometry(env.mj_model), np.array(height), np.array(DROP_THETA_HIP),
        np.array(DROP_THETA_KNEE),
    )  # fmt: skip
    lowest = min(float(knee[1]), float(foot[1]))
    if lowest <= 0.0:
        raise ValueError(
            f"--drop-height {height} starts the leg {-lowest:.3f} m below the ground; use a "
            f"height above {height - lowest:.3f} m"
        )
