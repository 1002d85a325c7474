"""`python -m tdpo_jax.render`: record one greedy episode of a saved policy and draw it (a video
and/or a frame strip); the recording and drawing live in `tdpo_jax.render`."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Literal

from tdpo_jax.cli import enable_x64, parse_args, parse_env_options, run_or_exit


@dataclasses.dataclass(frozen=True)
class RenderArgs:
    """Render one greedy episode of a saved policy: a video (.mp4/.gif) and/or a frame strip."""

    env: str
    """Registered environment name: a leg (leg, leg_100hz, ...) or a pendulum env."""
    policy: Path
    """Policy .npz (ours, or a reference agent from experiments/reference_agents/), or a
    training run's checkpoint directory, <run>/checkpoint/<iteration>."""
    out: Path | None = None
    """Video file, .mp4 (H.264) or .gif."""
    strip: Path | None = None
    """Frame-strip image (e.g. .png): drawings at --strip-times above the height traces."""
    strip_times: tuple[float, ...] = ()
    """Times (s) of the strip's drawings (default: 8 evenly spaced over the episode)."""
    duration: float | None = None
    """Simulated seconds to record (default: the env's horizon, tdpo_defaults['horizon'])."""
    drop_height: float | None = None
    """Leg only: hip height (m) of the fixed drop (default 0.7, in the reference's fixed
    posture θ_hip = −0.8726, θ_knee = −1.7453 rad, at rest)."""
    random_start: bool = False
    """Draw the initial state from the env's own distribution (key from --seed) instead of the
    leg's fixed drop. Non-leg envs always do."""
    seed: int = 0
    """Reset key PRNGKey(seed): the random start, and the leg's observation-noise offset."""
    fps: int | None = None
    """Video frames per second (default 50, or lower where the env records fewer states)."""
    slowdown: float = 1.0
    """Play the video this many times slower than real time."""
    width: int = 480
    """Video width in pixels (even)."""
    height: int = 480
    """Video height in pixels (even)."""
    renderer: Literal["matplotlib", "mujoco"] = "matplotlib"
    """'matplotlib': the planar drawing, on any machine. 'mujoco': MuJoCo's renderer (the leg
    only), which needs OpenGL: set MUJOCO_GL=egl (GPU machine) or MUJOCO_GL=osmesa."""
    env_option: tuple[str, ...] = ()
    """Environment config overrides as KEY=VALUE (applied after the fixed drop's)."""
    x64: bool = False
    """Compute in float64."""
    policy_kind: Literal["auto", "mlp", "transformed"] = "auto"
    """As `tdpo_jax.evaluate`: 'mlp' our policy, 'transformed' a baseline's (its action
    squash/scale and observation normalisation), 'auto' by the file's keys."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.render`; exits 2 with one line on bad input (a
    RuntimeError too: MuJoCo's renderer without an OpenGL backend says what to set), a NaN
    policy or an episode that diverges included (nothing drawn)."""
    args = parse_args(RenderArgs, argv, "python -m tdpo_jax.render", RenderArgs.__doc__)
    enable_x64(args.x64)
    summary = run_or_exit(lambda: _run(args), also=(RuntimeError,))
    print(json.dumps(summary, indent=2))


def _run(args: RenderArgs) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp

    from tdpo_jax import envs
    from tdpo_jax.evaluate import load_for_env
    from tdpo_jax.fields import check_seed
    from tdpo_jax.policy import check_finite, check_policy_fits
    from tdpo_jax.render import (
        DROP_HEIGHT,
        check_drop,
        control_rate,
        drop_overrides,
        is_leg,
        render,
    )
    from tdpo_jax.rundir.directory import check_output_file

    if args.out is None and args.strip is None:
        raise ValueError("nothing to write: pass --out VIDEO and/or --strip IMAGE")
    if not args.policy.exists():
        raise FileNotFoundError(f"policy file {str(args.policy)!r} does not exist")
    leg = is_leg(envs.env_class(args.env))
    if args.drop_height is not None and (not leg or args.random_start):
        raise ValueError("--drop-height sets the leg's fixed drop: a leg env, no --random-start")
    overrides = parse_env_options(args.env_option)
    height = DROP_HEIGHT if args.drop_height is None else args.drop_height
    if leg and not args.random_start:
        overrides = {**drop_overrides(height), **overrides}
    env = envs.make(args.env, **overrides)
    if leg and not args.random_start:
        check_drop(env, height)
    check_seed(args.seed)
    params, env = load_for_env(args.policy, env, args.policy_kind, dtype=jnp.zeros(()).dtype)
    check_policy_fits(params, env.observation_size, env.action_size, args.env)
    check_finite(params, f"policy {str(args.policy)!r}")  # a NaN policy draws nothing true
    rate = control_rate(env)
    episode = env.tdpo_defaults["horizon"]
    horizon = episode
    if args.duration is not None:
        if not math.isfinite(args.duration):
            raise ValueError(f"invalid --duration {args.duration}; valid: a finite number of s")
        horizon = round(args.duration * rate)
        if horizon < 2:
            raise ValueError(f"--duration {args.duration} s is under two steps of {args.env}")
        if horizon > episode:
            raise ValueError(
                f"invalid --duration {args.duration} s: {args.env}'s episodes last "
                f"{episode / rate:g} s ({episode} steps); valid: 2 steps ({2 / rate:g} s) … "
                f"{episode / rate:g} s"
            )
    end = horizon / rate
    outside = [t for t in args.strip_times if not 0.0 <= t <= end]
    if outside:
        raise ValueError(
            f"--strip-times {outside[0]:g} is outside the episode drawn; valid: times in "
            f"0 … {end:g} s"
        )
    for flag, path in (("--out", args.out), ("--strip", args.strip)):
        if path is not None:
            check_output_file(path, flag)  # once every input is checked, before any work
    summary = render(
        env, params, jax.random.PRNGKey(args.seed), horizon, args.out, args.strip,
        fps=args.fps, slowdown=args.slowdown, size=(args.width, args.height),
        renderer=args.renderer, times=args.strip_times,
    )  # fmt: skip
    return {"env": args.env, "policy": str(args.policy), "steps": horizon, **summary}
