"""Planar matplotlib drawings of a recorded episode: the leg on its rail, the pendulum.

Backend-independent: a drawing reads only an `Episode` (recorded signals, see `tdpo_jax.render`)
and the link lengths, never the physics state, so it draws any leg backend the same way and
needs no OpenGL. Each `*_painter(ax, episode)` draws frame 0 on a matplotlib Axes and returns
`paint(i)`, which moves the artists to recorded step i.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle, FancyArrowPatch, Rectangle

Paint = Callable[[int], None]
STANDARD_GRAVITY = 9.81


class LegGeometry(NamedTuple):
    """The leg's planar kinematics, read from its MjModel (envs/leg/leg.xml)."""

    rail_x: float  # m, x of the slider rail and the hip axis
    thigh: float  # m, hip axis to knee axis
    shank: float  # m, knee axis to foot
    weight: float  # N, the moving mass (base, thigh, shank) times g


class Episode(NamedTuple):
    """What a drawing reads of one recorded episode, all host arrays over the same [n] steps."""

    kind: str  # "leg" or "pendulum"
    time: np.ndarray  # [n] s, the simulated time of each recorded state
    signals: dict[str, np.ndarray]  # leg: render.LEG_SIGNALS; pendulum: theta, torque
    geometry: Any  # LegGeometry for the leg, the rod length (m) for the pendulum


def leg_geometry(mj_model: Any) -> LegGeometry:
    """Link lengths and rail position of the leg's MjModel (bodies base/upperleg/lowerleg)."""
    rail_x = float(mj_model.body("base").pos[0] + mj_model.body("upperleg").pos[0])
    thigh = float(np.linalg.norm(mj_model.body("lowerleg").pos))
    shank = float(np.linalg.norm(mj_model.site("foot-center").pos))
    weight = float(np.sum(mj_model.body_mass)) * STANDARD_GRAVITY
    return LegGeometry(rail_x, thigh, shank, weight)


def leg_points(
    geometry: LegGeometry, hip_z: np.ndarray, theta_hip: np.ndarray, theta_knee: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(hip, knee, foot) positions [..., 2] as (x, z), m.

    The hinges turn about −y and θ_hip = −π/2 points the thigh straight down (the joints' `ref`
    in leg.xml), so a link at world angle φ = θ_hip (+ θ_knee) runs along (cos φ, sin φ).
    """
    hip = np.stack([np.full_like(hip_z, geometry.rail_x), hip_z], axis=-1)
    knee = hip + geometry.thigh * np.stack([np.cos(theta_hip), np.sin(theta_hip)], axis=-1)
    knee_angle = theta_hip + theta_knee
    foot = knee + geometry.shank * np.stack([np.cos(knee_angle), np.sin(knee_angle)], axis=-1)
    return hip, knee, foot


def leg_painter(ax: Axes, episode: Episode) -> Paint:
    """The rail, slider, thigh, shank and ground, with the ground force as an upward arrow
    (0.05 m per body weight), up to 0.1 m above the episode's highest hip."""
    geometry, s = episode.geometry, episode.signals
    hip, knee, foot = leg_points(geometry, s["hip_z"], s["theta_hip"], s["theta_knee"])
    top = float(np.max(s["hip_z"])) + 0.1
    reach = 1.25 * (geometry.thigh + geometry.shank)
    left, right = geometry.rail_x - reach, geometry.rail_x + reach
    ax.set(xlim=(left, right), ylim=(-0.05, top), aspect="equal")
    ax.axis("off")
    ax.add_patch(
        Rectangle((left, -0.05), right - left, 0.05, color="0.75", hatch="///", fill=False)
    )
    ax.plot([left, right], [0, 0], color="0.3", lw=1.5)
    ax.plot([geometry.rail_x] * 2, [0, top], color="0.6", lw=3, solid_capstyle="butt")
    slider = ax.add_patch(Rectangle((0, 0), 0.04, 0.03, color="tab:red", zorder=3))
    (thigh,) = ax.plot([], [], color="tab:green", lw=6, solid_capstyle="round", zorder=4)
    (shank,) = ax.plot([], [], color="tab:blue", lw=5, solid_capstyle="round", zorder=4)
    (joints,) = ax.plot([], [], "o", color="k", ms=6, zorder=5)
    arrow = ax.add_patch(
        FancyArrowPatch((0, 0), (0, 0), color="tab:orange", mutation_scale=15, zorder=6)
    )
    label = ax.text(0.98, 0.98, "", transform=ax.transAxes, va="top", ha="right",
                    family="monospace")  # fmt: skip

    def paint(i: int) -> None:
        slider.set_xy((geometry.rail_x - 0.02, hip[i, 1] - 0.015))
        thigh.set_data([hip[i, 0], knee[i, 0]], [hip[i, 1], knee[i, 1]])
        shank.set_data([knee[i, 0], foot[i, 0]], [knee[i, 1], foot[i, 1]])
        joints.set_data([hip[i, 0], knee[i, 0]], [hip[i, 1], knee[i, 1]])
        force = max(float(s["ground_force"][i]), 0.0)
        length = 0.05 * force / geometry.weight
        arrow.set_positions(tuple(foot[i]), (foot[i, 0], foot[i, 1] + length))
        arrow.set_visible(length > 1e-3)
        label.set_text(f"t {episode.time[i]:5.3f} s\nhip {hip[i, 1]:.3f} m\nF {force:5.1f} N")

    paint(0)
    return paint


def pendulum_painter(ax: Axes, episode: Episode) -> Paint:
    """The rod from its pivot (θ = 0 upright, θ = π hanging) and the applied torque's value."""
    length, s = episode.geometry, episode.signals
    tip = length * np.stack([-np.sin(s["theta"]), np.cos(s["theta"])], axis=-1)
    ax.set(xlim=(-1.3 * length, 1.3 * length), ylim=(-1.3 * length, 1.3 * length), aspect="equal")
    ax.axis("off")
    (rod,) = ax.plot([], [], color="tab:blue", lw=6, solid_capstyle="round")
    bob = ax.add_patch(Circle((0, 0), 0.06 * length, color="tab:blue"))
    ax.plot([0], [0], "o", color="k", ms=8)
    label = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", family="monospace")

    def paint(i: int) -> None:
        rod.set_data([0, tip[i, 0]], [0, tip[i, 1]])
        bob.center = tuple(tip[i])
        label.set_text(f"t {episode.time[i]:5.2f} s\nu {s['torque'][i]:+.2f} N·m")

    paint(0)
    return paint


def painter(ax: Axes, episode: Episode) -> Paint:
    """The drawing of `episode.kind` on `ax`."""
    if episode.kind == "leg":
        return leg_painter(ax, episode)
    if episode.kind == "pendulum":
        return pendulum_painter(ax, episode)
    raise ValueError(f"no drawing for episode kind {episode.kind!r}; drawn: leg, pendulum")
