"""Where E7's zero-advantage DeVine pairs come from (Brax inverted_pendulum, MJX, TDPO's start).

The batch of `e7_gradient_probe.py` (512 pairs, window 10, T 200, γ 0.99, key 1, the reference's
branch times), rolled out pair by pair so that the perturbed run's own termination step is known
too: how many branch times fall at or after the base episode's end (Â = 0 exactly), and why the
other zero pairs are zero, for σ 0.1 (the probe's) and larger σ on the same draws. The reward is
1 per alive step, so Â ≠ 0 exactly when the perturbation moves the termination step.

Usage: python experiments/e7_zero_pairs.py \
    --json experiments/results/compare/e7_inverted_pendulum/zero_pairs.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import brax.envs
import jax
import jax.numpy as jnp
import numpy as np

from tdpo_jax import devine
from tdpo_jax.config import for_env
from tdpo_jax.iteration import init_train_state
from tdpo_jax.rollout import rollout


def summary(base_q, base_steps, pert_q, pert_steps, times, noise, window: int) -> dict:
    """The zero-advantage pairs by cause (all arguments [N] numpy arrays)."""
    zero = np.abs(pert_q - base_q) <= 1e-6
    ended = times >= base_steps
    alive = ~ended
    moved = pert_steps != base_steps
    before_end = base_steps - times  # steps from t_i to the base's end
    shift = (pert_steps - base_steps)[alive]
    return {
        "branch_at_or_after_end": float(ended.mean()),
        "advantage_zero": float(zero.mean()),
        "after_end_all_exactly_zero": bool(np.all(pert_q[ended] == base_q[ended])),
        "zero_pairs_after_end": float((zero & ended).sum() / zero.sum()),
        "alive_pairs": int(alive.sum()),
        "alive_zero": int((alive & zero).sum()),
        "alive_zero_termination_unchanged": int((alive & zero & ~moved).sum()),
        "alive_nonzero_termination_moved": int((alive & ~zero & moved).sum()),
        "alive_zero_within_4_steps_of_end": int((alive & zero & (before_end <= 4)).sum()),
        "alive_window_past_end": int((alive & (times + window > base_steps)).sum()),
        "alive_zero_mean_abs_noise": float(np.abs(noise[alive & zero]).mean()),
        "alive_nonzero_mean_abs_noise": float(np.abs(noise[alive & ~zero]).mean()),
        "termination_shift_min_max": [int(shift.min()), int(shift.max())],
        "termination_earlier": int((shift < 0).sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    env = brax.envs.get_environment("inverted_pendulum", backend="mjx")
    config, hparams = for_env(env, horizon=200, discount=0.99, num_pairs=512, window=10)
    params = init_train_state(env, config, jax.random.PRNGKey(0), hparams).params
    num, horizon, window = config.num_pairs, config.horizon, config.window
    # devine.sample's draws for key 1 (reference mode, K = 1)
    key_time, key_noise, key_reset = jax.random.split(jax.random.PRNGKey(1), 3)
    times = devine.branch_times(key_time, num, hparams.discount, horizon, window)
    noise = jax.random.normal(key_noise, (num, env.action_size))
    keys = jax.random.split(key_reset, num)

    def run(key, time, offset):
        result = rollout(env, params, key, horizon=horizon, discount=hparams.discount,
                         branch_time=time, offset=offset, window=window)  # fmt: skip
        return result.branch_return, result.steps

    run = jax.jit(jax.vmap(run))
    base_q, base_steps = map(np.asarray, run(keys, times, jnp.zeros_like(noise)))
    result = {"env": "brax:inverted_pendulum (mjx)", "num_pairs": num, "horizon": horizon,
              "window": window, "discount": 0.99, "base_steps_mean": float(base_steps.mean()),
              "base_steps_min_max": [int(base_steps.min()), int(base_steps.max())]}  # fmt: skip
    for sigma in (0.1, 0.3, 1.0):
        pert_q, pert_steps = map(np.asarray, run(keys, times, sigma * noise))
        result[f"sigma_{sigma:g}"] = summary(
            base_q, base_steps, pert_q, pert_steps, np.asarray(times), np.asarray(noise[:, 0]),
            window,
        )  # fmt: skip
    print(json.dumps(result, indent=1))
    args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
