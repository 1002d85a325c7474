"""Each method's settings per env: the paper's Table 3 where it gives them
(docs/experiments.md#baselines).

Table 3 (soft horizon scaling) gives discount, GAE λ, sampling and optimisation batches and
TD3's buffer, warm-up and batch for the 20 / 100 / 500 Hz pendulums; the 20 Hz column applies to
every 200-step pendulum (delays, non-local rewards, the NLR pendulum). Anything Table 3 does not
name is the adapter's default (`DEFAULTS` in each adapter module: the library's own, documented
where we changed one). `overrides` come last (the compare CLI's `--option METHOD.KEY=VALUE`).
"""

from __future__ import annotations

from typing import Any

# Table 3 columns: 1x (dt 0.05, 200 steps), 5x (dt 0.01, 1000), 25x (dt 0.002, 5000).
_DISCOUNT = (0.99, 0.998, 0.9996)
_TABLE3: dict[str, dict[str, tuple]] = {
    "td3": {
        "gamma": _DISCOUNT,
        "buffer_size": (50_000, 250_000, 1_250_000),
        "fill_buffer": (100, 500, 2500),  # initial random steps
        "batch_size": (128, 640, 3200),
    },
    "trpo": {
        "gamma": _DISCOUNT,
        "gae_lambda": (0.98, 0.996, 0.9992),
        "n_steps": (16, 80, 400),  # × 64 envs = sampling batch 1024 / 5120 / 25600
        "batch_size": (128, 640, 3200),  # value batch
    },
    "ppo": {  # Brax: sampling batch = num_envs 16 × unroll; minibatch = batch_size 4 × unroll
        "discounting": _DISCOUNT,
        "gae_lambda": (0.95, 0.99, 0.998),
        "unroll_length": (16, 80, 400),  # 256 / 1280 / 6400 per update, minibatch 64/320/1600
    },
    "rejax_ppo": {  # rejax: sampling batch = num_envs 4 × num_steps
        "gamma": _DISCOUNT,
        "gae_lambda": (0.95, 0.99, 0.998),
        "num_steps": (64, 320, 1600),
    },
}
METHODS = ("tdpo", "ppo", "td3", "trpo", "rejax_ppo")
# Tuned, not from the paper: the NLR pendulum's terminal reward is C_R·R ≈ 1.3e4·R, and Brax PPO
# with reward_scaling 1 diverges on it; 1e-3 was the best of {1e-4, 1e-3, 1e-2} in the sweep
# recorded in issue 9 (Brax PPO, pendulum_nlr_v1, 3 seeds).
_NLR = {"ppo": {"reward_scaling": 1e-3}}


def horizon_column(env_name: str) -> int | None:
    """Table 3's column of a registered pendulum name (None: not a Table 3 env)."""
    if env_name.startswith("pendulum_25x"):
        return 2
    if env_name.startswith("pendulum_5x"):
        return 1
    if env_name.startswith("pendulum"):
        return 0
    return None


def method_settings(method: str, env_name: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """Settings passed to a method's adapter on `env_name` (Table 3, then `overrides`).

    Raises:
      ValueError: unknown method.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    column = horizon_column(env_name)
    table = {} if column is None or method == "tdpo" else _TABLE3[method]
    tuned = _NLR.get(method, {}) if env_name.startswith("pendulum_nlr") else {}
    return {**{key: values[column] for key, values in table.items()}, **tuned, **overrides}
