"""Why TDPO with γ = 0.99 stalls on the stand-up pendulum: measurements at fixed policies.

    python experiments/pendulum_diagnostics.py --out experiments/results/pendulum_diagnostics.json

For a policy θ (the initial one; the plateau policy a run with the old defaults, γ 0.99 and C₂ 125,
reaches; and the policy of the new defaults) and each training discount γ, all other settings the
env's defaults:
  * antithetic DeVine pairs: one branch (t, ε) run with +ε and −ε gives Â₊, Â₋. The odd part
    (Â₊ − Â₋)/2 is what the surrogate's linear model can explain, the even part (Â₊ + Â₋)/2 is
    what it cannot. Their RMS ratio is the non-linearity at that σ: for a smooth return it falls
    ∝ σ as σ → 0; if it does not fall, Q jumps (the return is not differentiable at this scale).
  * per-sample surrogate gradients g_i of 2048 pairs: SNR = ‖ḡ‖² / (tr Cov(g_i)/N) at the default
    N (≈ 1: one batch's gradient is as much noise as signal), the share of Σ‖g_i‖² carried by the
    largest 1 % (heavy tails), and the mean cosine between independent batches of N.
  * the autodiff gradient of the γ-discounted payoff through the dynamics (Theorem 3.1's
    right-hand side) over 256 states: its cosine with the mean DeVine gradient and its roughness
    mean_s ‖∇η(s)‖ / ‖mean_s ∇η(s)‖ (≫ 1: per-state gradients are huge and cancel).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from tdpo_jax import devine, envs
from tdpo_jax.config import HParams, TDPOConfig, for_env
from tdpo_jax.envs.pendulum.dynamics import angle_normalize
from tdpo_jax.iteration import init_train_state
from tdpo_jax.rollout import record_trajectory, rollout
from tdpo_jax.surrogate import surrogate
from tdpo_jax.train import make_train

DISCOUNTS = (0.9, 0.95, 0.97, 0.99)
SIGMA_FACTORS = (1.0, 0.25, 0.0625)
ANTITHETIC_PAIRS = 2048
GRADIENT_PAIRS = 2048
AUTODIFF_STATES = 256


def antithetic_stats(
    env, params, config: TDPOConfig, hparams: HParams, key: jax.Array, std: float
) -> dict[str, float]:
    """Â₊, Â₋ of ANTITHETIC_PAIRS branches (t ~ the DeVine law at γ, ε ~ N(0, std²))."""
    key_time, key_noise, key_reset = jax.random.split(key, 3)
    times = devine.branch_times(
        key_time, ANTITHETIC_PAIRS, hparams.discount, config.horizon, config.window
    )
    offsets = jax.random.normal(key_noise, (ANTITHETIC_PAIRS, env.action_size)) * std
    resets = jax.random.split(key_reset, ANTITHETIC_PAIRS)

    def q(reset, t, offset):
        result = rollout(
            env,
            params,
            reset,
            horizon=config.horizon,
            discount=hparams.discount,
            branch_time=t,
            offset=offset,
            window=config.window,
        )
        return result.branch_return

    run = jax.jit(jax.vmap(q))
    base = run(resets, times, jnp.zeros_like(offsets))
    plus = run(resets, times, offsets) - base
    minus = run(resets, times, -offsets) - base
    odd, even = (plus - minus) / 2, (plus + minus) / 2

    def rms(x):
        return float(jnp.sqrt(jnp.mean(x**2)))

    return {
        "advantage_std": float(jnp.std(plus)),
        "odd_rms": rms(odd),
        "even_rms": rms(even),
        "nonlinearity": rms(even) / rms(odd),
    }


def gradient_stats(
    env, params, config: TDPOConfig, hparams: HParams, key: jax.Array
) -> dict[str, float]:
    """SNR, tail share and batch agreement of the DeVine gradient; its match with autodiff."""
    key_batch, key_states = jax.random.split(key)
    big = dataclasses.replace(config, num_pairs=GRADIENT_PAIRS)
    log_std = jnp.full((env.action_size,), jnp.log(hparams.init_exploration_std))
    batch = jax.jit(lambda k: devine.sample(env, params, log_std, k, big, hparams))(key_batch)

    def one(i):
        row = jax.tree.map(lambda x: x[i][None], batch)
        return ravel_pytree(jax.grad(surrogate)(params, row))[0]

    per_sample = jax.jit(jax.vmap(one))(jnp.arange(GRADIENT_PAIRS))  # [N, P]
    mean = per_sample.mean(0)
    n = config.num_pairs
    snr = jnp.vdot(mean, mean) / (jnp.sum(per_sample.var(0, ddof=1)) / n)
    sq = jnp.sort(jnp.sum(per_sample**2, axis=1))[::-1]
    batches = per_sample[: (GRADIENT_PAIRS // n) * n].reshape(-1, n, mean.shape[0]).mean(1)
    unit = batches / jnp.linalg.norm(batches, axis=1, keepdims=True)
    cos = unit @ unit.T
    mean_cos = (jnp.sum(cos) - jnp.trace(cos)) / (cos.shape[0] * (cos.shape[0] - 1))

    flat, unravel = ravel_pytree(params)

    def payoff(theta, k):
        return rollout(
            env, unravel(theta), k, horizon=config.horizon, discount=hparams.discount
        ).discounted_return

    states = jax.random.split(key_states, AUTODIFF_STATES)
    grads = jax.jit(jax.vmap(jax.grad(payoff), in_axes=(None, 0)))(flat, states)  # [S, P]
    autodiff = grads.mean(0)
    cos_autodiff = jnp.vdot(mean, autodiff) / (jnp.linalg.norm(mean) * jnp.linalg.norm(autodiff))
    roughness = jnp.mean(jnp.linalg.norm(grads, axis=1)) / jnp.linalg.norm(autodiff)
    return {
        "snr_at_default_n": float(snr),
        "top1pct_share_of_sum_sq": float(jnp.sum(sq[: GRADIENT_PAIRS // 100]) / jnp.sum(sq)),
        "mean_cosine_between_batches": float(mean_cos),
        "cosine_with_autodiff": float(cos_autodiff),
        "autodiff_roughness": float(roughness),
    }


def behaviour(env, params, horizon: int) -> dict[str, float]:
    """What a policy does from 256 initial states: upright at the end, still spinning, score."""
    states = jax.random.split(jax.random.PRNGKey(0), AUTODIFF_STATES)
    traj, _ = jax.jit(jax.vmap(lambda k: record_trajectory(env, params, k, horizon)))(states)
    theta = angle_normalize(traj.pipeline_state.theta[:, -horizon // 10 :])
    speed = jnp.abs(traj.pipeline_state.theta_dot[:, -horizon // 10 :])
    upright = jnp.all(jnp.abs(theta) < 0.2, axis=1)
    spinning = jnp.mean(speed, axis=1) > 3.0
    gamma = env.tdpo_defaults.get("payoff_discount", env.tdpo_defaults["discount"])
    weights = gamma ** jnp.arange(horizon)
    payoff = (1 - gamma) / (1 - gamma**horizon) * traj.reward @ weights
    return {
        "upright_at_end": float(jnp.mean(upright)),
        "spinning_at_end": float(jnp.mean(spinning)),
        "payoff_mean": float(jnp.mean(payoff)),
        "payoff_upright_mean": float(jnp.sum(payoff * upright) / jnp.maximum(1, jnp.sum(upright))),
    }


def measure(
    env_name: str, params, label: str, seed: int, discounts=DISCOUNTS
) -> list[dict[str, Any]]:
    """One row per training discount at the policy `params`."""
    env = envs.make(env_name)
    rows = []
    for gamma in discounts:
        config, hparams = for_env(env, discount=gamma)
        hparams = HParams(*(jnp.asarray(h) for h in hparams))
        config = dataclasses.replace(config, payoff_discount=None)
        keys = jax.random.split(jax.random.PRNGKey(1000 + seed), 2)
        row: dict[str, Any] = {"policy": label, "discount": gamma}
        row.update(behaviour(env, params, config.horizon))
        sigma0 = float(hparams.init_exploration_std)
        for factor in SIGMA_FACTORS:
            stats = antithetic_stats(env, params, config, hparams, keys[0], sigma0 * factor)
            row.update({f"{k}@sigma0x{factor:g}": v for k, v in stats.items()})
        row.update(gradient_stats(env, params, config, hparams, keys[1]))
        print(json.dumps(row))
        rows.append(row)
    return rows


# The settings before issue 9 (γ 0.99 = Table 3's, C.9's C₂) and the env's current defaults.
OLD_DEFAULTS = {"discount": 0.99, "wasserstein_coef": 125.0}
NEW_DEFAULTS: dict[str, float] = {}


def trained_policy(env_name: str, iterations: int, seed: int, settings: dict[str, float]):
    """The policy a run with `settings` (others: env defaults) reaches after `iterations`."""
    env = envs.make(env_name)
    config, hparams = for_env(env, **settings)
    hparams = HParams(*(jnp.asarray(h) for h in hparams))
    state, _ = jax.jit(make_train(env, config, iterations))(jax.random.PRNGKey(seed), hparams)
    return state.params


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pendulum")
    parser.add_argument("--plateau-iterations", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--discounts", type=float, nargs="*", default=list(DISCOUNTS))
    parser.add_argument(
        "--trained-discounts",
        type=float,
        nargs="*",
        default=None,
        help="policies trained with the env defaults at these γ (default: the "
        "old and the new defaults)",
    )
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    env = envs.make(args.env)
    config, hparams = for_env(env)
    initial = init_train_state(env, config, jax.random.PRNGKey(args.seed), hparams).params
    rows = measure(args.env, initial, "initial", args.seed, args.discounts)
    policies = [("old_defaults", OLD_DEFAULTS), ("new_defaults", NEW_DEFAULTS)]
    if args.trained_discounts is not None:
        policies = [(f"trained_gamma{g:g}", {"discount": g}) for g in args.trained_discounts]
    for name, settings in policies:
        params = trained_policy(args.env, args.plateau_iterations, args.seed, settings)
        label = f"{name}_{args.plateau_iterations}it"
        rows += measure(args.env, params, label, args.seed, args.discounts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result = {
        "env": args.env,
        "seed": args.seed,
        "rows": rows,
        "device": "2-core CPU of the dev machine (shared)",
    }
    args.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
