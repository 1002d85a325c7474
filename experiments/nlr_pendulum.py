"""Experiment E1: does TDPO learn the swinging pendulum's target oscillation?

Trains TDPO on a `pendulum_nlr_v*` env, then scores the final deterministic policy on a fixed set
of initial states: the achieved peak frequency, offset (mean of θ − π) and standard deviation of
the angle signal against the env's targets, and the payoff. Writes a run directory (as
`python -m tdpo_jax.train` does), `nlr_eval.json` and `nlr_eval.png` (signals and spectra).

    python experiments/nlr_pendulum.py --env pendulum_nlr_v1 --iterations 500
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import tyro

from tdpo_jax import envs
from tdpo_jax.config import for_env
from tdpo_jax.envs.pendulum.nlr import NLRPendulum, nlr_reward_terms
from tdpo_jax.iteration import normalizer
from tdpo_jax.rollout import record_trajectory
from tdpo_jax.train.run import RunOptions, run_training

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


@dataclasses.dataclass
class Args:
    """Train on an NLR pendulum and measure the learnt oscillation."""

    env: str = "pendulum_nlr_v1"
    """A registered pendulum_nlr name."""
    iterations: int = 500
    """TDPO iterations."""
    seed: int = 0
    """Training seed."""
    episodes: int = 16
    """Initial states the final policy is scored on (keys 0..episodes−1 of a fixed stream)."""
    run_dir: Path = Path("runs/nlr_pendulum")
    """Where the run directory and the evaluation files go."""
    overwrite: bool = False
    """Replace a previous run (and its evaluation files) in run_dir."""


def evaluate(env: NLRPendulum, params, episodes: int) -> dict:
    """Signal statistics and payoff of the greedy policy from `episodes` fixed initial states."""
    cfg = env.config
    horizon = cfg.episode_length
    keys = jax.random.split(jax.random.PRNGKey(12345), episodes)
    states, _ = jax.vmap(lambda k: record_trajectory(env, params, k, horizon))(keys)
    signal = states.pipeline_state.signal[:, -1]  # [episodes, T+1], complete at the last step
    terms = jax.vmap(lambda s: nlr_reward_terms(s, cfg.dt, cfg))(signal)
    per_episode = {name: np.asarray(v) for name, v in terms._asdict().items()}
    discount = env.tdpo_defaults["discount"]
    weights = discount ** jnp.arange(horizon)
    payoff = np.asarray(normalizer(discount, horizon) * jnp.sum(states.reward * weights, axis=1))
    f_des = 1.0 / cfg.T_des
    return {
        "episodes": episodes,
        "normalized_discounted_payoff": float(payoff.mean()),
        "payoff_std": float(payoff.std()),
        "targets": {
            "frequency_band_hz": [f_des, 1.2 * f_des],
            "offset_rad": cfg.theta_offset,
            "std_rad_at_most": cfg.amplitude_std_target,
        },
        "achieved": {
            name: {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
            for name, v in per_episode.items()
        },
        "signals": np.asarray(signal).tolist(),
        "dt": cfg.dt,
    }


def plot(result: dict, path: Path, title: str) -> None:
    """Angle signals with the target offset ± std, and their one-sided power spectra."""
    signals, dt = np.asarray(result["signals"]), result["dt"]
    targets = result["targets"]
    time = np.arange(signals.shape[1]) * dt
    fig, (ax_t, ax_f) = plt.subplots(1, 2, figsize=(12, 3.8))
    for s in signals:
        ax_t.plot(time, s, lw=0.8, alpha=0.7)
    off, amp = targets["offset_rad"], targets["std_rad_at_most"]
    ax_t.axhline(off, color="k", ls="--", label="target offset")
    ax_t.axhspan(off - amp, off + amp, color="k", alpha=0.08, label="offset ± target std")
    ax_t.set(xlabel="time (s)", ylabel="θ − π (rad)")
    ax_t.legend(loc="lower right")
    freqs = np.fft.rfftfreq(signals.shape[1], dt)[1:]
    power = 2 * np.abs(np.fft.rfft(signals, axis=1)[:, 1:]) ** 2
    ax_f.semilogy(freqs, power.T, lw=0.8, alpha=0.7)
    ax_f.axvspan(*targets["frequency_band_hz"], color="g", alpha=0.2, label="rewarded band")
    ax_f.set(xlabel="frequency (Hz)", ylabel="AC power", xlim=(0, 6))
    ax_f.legend()
    for ax in (ax_t, ax_f):
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args: Args) -> dict:
    env = envs.make(args.env)
    if not isinstance(env, NLRPendulum):
        raise SystemExit(f"error: --env must be a pendulum_nlr name, got {args.env!r}")
    config, hparams = for_env(env)
    if args.overwrite:  # the evaluation files are this script's, not the run's
        for name in ("nlr_eval.png", "nlr_eval.json"):
            (args.run_dir / name).unlink(missing_ok=True)
    options = RunOptions(chunk_size=25, checkpoint=False, log=())
    state, summary = run_training(
        env, config, hparams, seed=args.seed, num_iterations=args.iterations,
        run_dir=args.run_dir, env_name=args.env, options=options, overwrite=args.overwrite,
    )  # fmt: skip
    result = {"env": args.env, "training": summary, **evaluate(env, state.params, args.episodes)}
    result["device"] = jax.devices()[0].device_kind
    plot(result, args.run_dir / "nlr_eval.png", args.env)
    (args.run_dir / "nlr_eval.json").write_text(json.dumps(result, indent=2))
    a, t = result["achieved"], result["targets"]
    print(f"payoff {result['normalized_discounted_payoff']:+.4f} ± {result['payoff_std']:.4f}")
    print(f"peak frequency {a['peak_frequency']['mean']:.3f} Hz (band {t['frequency_band_hz']})")
    print(f"offset {a['mean']['mean']:.4f} rad (target {t['offset_rad']:.4f})")
    print(f"std {a['std']['mean']:.4f} rad (target ≤ {t['std_rad_at_most']})")
    return result


if __name__ == "__main__":
    main(tyro.cli(Args))
