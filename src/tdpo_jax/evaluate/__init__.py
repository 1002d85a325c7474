"""Evaluating a saved policy on an env (`python -m tdpo_jax.evaluate --env leg --policy F`).

The score is the reference's headline metric, the normalised discounted payoff
(1−γ)/(1−γ^T) · mean_i Σ_{t<T} γ^t r_t (docs/algorithm.md#logged-payoff), over a fixed,
seed-determined set of initial states: reset keys `jax.random.split(PRNGKey(seed), episodes)`, all
episodes in one vmapped `rollout`, at the env's own metric (`tdpo_jax.scoring`, which every tool
scores with). Optionally writes the numbers as JSON and plots one episode (the first key).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import jax
import numpy as np
from brax.envs.base import Env

from tdpo_jax.policy import Params, check_finite, load_policy
from tdpo_jax.rollout import RolloutResult, record_trajectory
from tdpo_jax.scoring import env_metric, payoff_scale, rollouts

__all__ = ["env_metric", "episode_scores", "evaluate_policy", "load_for_env", "plot_episode"]


def evaluate_policy(
    env: Env,
    params: Params,
    key: jax.Array,
    episodes: int,
    horizon: int,
    discount: float,
) -> dict[str, float | int]:
    """Greedy rollouts of μ_θ from `episodes` initial states; payoff and return statistics.

    Args: as `episode_scores`.
    Raises:
      ValueError: `episodes` < 1, or a parameter is NaN or inf.
    Returns:
      `normalized_discounted_payoff` and `undiscounted_return` (the means over episodes of
      `episode_scores`), each with `_std`, `_min`, `_max`, `_median` over episodes, plus
      `episodes`, `horizon`, `discount`.
    """
    stats: dict[str, float | int] = {}
    for name, values in episode_scores(env, params, key, episodes, horizon, discount).items():
        stats[name] = float(values.mean())
        stats[f"{name}_std"] = float(values.std())
        stats[f"{name}_min"] = float(values.min())
        stats[f"{name}_max"] = float(values.max())
        stats[f"{name}_median"] = float(np.median(values))  # a few failed states move the mean
    stats.update(episodes=episodes, horizon=horizon, discount=float(discount))
    return stats


def episode_scores(
    env: Env,
    params: Params,
    key: jax.Array,
    episodes: int,
    horizon: int,
    discount: float,
) -> dict[str, np.ndarray]:
    """Each episode's score of greedy rollouts of μ_θ from `episodes` initial states.

    Args:
      env: any Brax env with `reset`/`step` (not auto-reset).
      params: policy parameters (`tdpo_jax.policy` layout).
      key: the reset keys are `jax.random.split(key, episodes)`.
      episodes: number of initial states N ≥ 1.
      horizon: T, rollout length (static).
      discount: γ.
    Raises:
      ValueError: `episodes` < 1, or a parameter is NaN or inf.
    Returns:
      [N] float64 arrays: `normalized_discounted_payoff` ((1−γ)/(1−γ^T)·Σγ^t r_t) and
      `undiscounted_return` (Σ r_t).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be ≥ 1, got {episodes}")
    check_finite(params)  # a NaN policy would score a plausible-looking number on some envs
    keys = jax.random.split(key, episodes)
    result = _batched_rollout(env, horizon, params, keys, discount)
    scale = payoff_scale(discount, horizon)
    return {
        "normalized_discounted_payoff": scale * np.asarray(result.discounted_return, np.float64),
        "undiscounted_return": np.asarray(result.undiscounted_return, np.float64),
    }


@functools.partial(jax.jit, static_argnums=(0, 1))
def _batched_rollout(
    env: Env, horizon: int, params: Params, keys: jax.Array, discount: jax.Array
) -> RolloutResult:
    # params and γ are traced, so evaluating another policy on the same env reuses the compile.
    return rollouts(env, params, keys, horizon, discount)


def plot_episode(env: Env, params: Params, key: jax.Array, horizon: int, path: str | Path) -> Path:
    """Plots one greedy episode from `env.reset(key)` as a PNG at `path`.

    Envs whose metrics hold the leg's physics keys (`theta_hip`, …) get joint angles, torques,
    heights and reward terms; any other env gets its observations, actions and reward.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    states, actions = jax.jit(lambda k: record_trajectory(env, params, k, horizon))(key)
    metrics = {name: np.asarray(value) for name, value in states.metrics.items()}
    rate = getattr(getattr(env, "config", None), "outer_rate", None)
    time = np.arange(horizon) / rate if rate else np.arange(horizon)
    reward, actions = np.asarray(states.reward), np.asarray(actions)
    if "theta_hip" in metrics:
        fig = _leg_figure(plt, time, metrics, actions, reward)
    else:
        fig = _generic_figure(plt, time, np.asarray(states.obs), actions, reward)
    for ax in fig.axes:
        ax.set_xlabel("time (s)" if rate else "step")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _leg_figure(plt: Any, time: np.ndarray, m: dict, actions: np.ndarray, reward: np.ndarray):
    fig, axes = plt.subplots(2, 2, figsize=(13, 7.5))
    ax = axes[0, 0]
    ax.plot(time, m["theta_hip"], label="θ hip")
    ax.plot(time, m["theta_knee"], label="θ knee")
    ax.set_ylabel("joint angle (rad)")
    ax = axes[0, 1]
    for j, joint in enumerate(("hip", "knee")):
        line = ax.plot(time, m[f"torque_{joint}"], label=f"applied {joint}")[0]
        ax.plot(time, actions[:, j], ls=":", color=line.get_color(), label=f"command {joint}")
    ax.set_ylabel("torque (N·m)")
    ax = axes[1, 0]
    for site in ("hip", "knee", "foot"):
        ax.plot(time, m[f"{site}_z"], label=f"{site} z")
    ax.plot(time, m["foot_x"], ls="--", label="foot x")
    ax.set_ylabel("position (m)")
    ax = axes[1, 1]
    ax.plot(time, reward, color="k", lw=1.5, label="reward")
    for name in sorted(k for k in m if k.startswith("reward/")):
        if np.any(m[name] != 0):
            ax.plot(time, m[name], lw=0.8, label=name.removeprefix("reward/"))
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylabel("reward and its terms (symlog)")
    for ax in axes.flat:
        ax.legend(fontsize=7, loc="best")
    return fig


def _generic_figure(plt: Any, time: np.ndarray, obs: np.ndarray, actions, reward: np.ndarray):
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    for j in range(obs.shape[-1]):
        axes[0].plot(time, obs[:, j], label=f"obs[{j}]")
    axes[0].set_ylabel("observation")
    for j in range(actions.shape[-1]):
        axes[1].plot(time, actions[:, j], label=f"action[{j}]")
    axes[1].set_ylabel("action")
    axes[2].plot(time, reward)
    axes[2].set_ylabel("reward")
    for ax in axes[:2]:
        ax.legend(fontsize=7)
    return fig


def load_for_env(
    path: str | Path, env: Env, kind: str = "auto", dtype: Any = None
) -> tuple[Params, Env]:
    """A saved policy's MLP and the env it acts in: ours as it is ('mlp'), or a baseline's with
    its action squash/scale and observation normalisation wrapped around the env
    ('transformed', `tdpo_jax.baselines.saved_policy`); 'auto' picks by the file's keys. `path`
    is a policy .npz or one of a training run's checkpoints (`<run>/checkpoint/<iteration>`,
    always 'mlp'). `dtype`: the parameters' (None: as saved).

    Raises:
      ValueError: a baseline's file read as 'mlp', a checkpoint read as 'transformed', or an
        unknown kind. FileNotFoundError: a directory that is no checkpoint.
    """
    from tdpo_jax.baselines import saved_policy

    if Path(path).is_dir():
        from tdpo_jax.rundir.checkpoint import checkpoint_policy

        if kind not in ("auto", "mlp"):
            raise ValueError(f"{path} is a TDPO run's checkpoint: its policy kind is 'mlp'")
        return checkpoint_policy(path, dtype), env
    transformed = saved_policy.has_transform(path)
    if kind == "auto":
        kind = "transformed" if transformed else "mlp"
    if kind == "mlp" and transformed:
        raise ValueError(f"{path} is a baseline's policy: pass --policy-kind transformed")
    if kind == "mlp":
        return load_policy(path, dtype), env
    if kind != "transformed":
        raise ValueError(f"policy kind must be 'auto', 'mlp' or 'transformed', got {kind!r}")
    params, transform = saved_policy.load_transformed_policy(path, dtype)
    return params, saved_policy.PolicyTransformEnv(env, transform)
