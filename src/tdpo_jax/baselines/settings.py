"""Each method's settings per env: the paper's Table 3 where it gives them
(docs/experiments.md#baselines).

Table 3 (soft horizon scaling) gives discount, GAE λ, sampling and optimisation batches and
TD3's buffer, warm-up and batch for the 20 / 100 / 500 Hz pendulums; the 20 Hz column applies to
every 200-step pendulum (delays, non-local rewards, the NLR pendulum). Anything Table 3 does not
name is the adapter's default (`DEFAULTS` in each adapter module: the library's own, documented
where we changed one). `overrides` come last (the compare CLI's `--option METHOD.KEY=VALUE`).
"""

from __future__ import annotations

import math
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
# Table 8 (the long-horizon leg: 4 kHz, T = 8000): the horizon-scaled values. Its batches are per
# worker (the paper's collective batch is × 144 workers); one process here takes the per-worker
# sampling batch of 40000 steps per update (five episodes' worth). Table 8 gives no optimisation
# batch for PPO: four minibatches, as Tables 3 and 5. Entropy 0 for PPO on the leg (C.10.2; Brax's
# entropy_cost defaults to 1e-4, rejax's ent_coef to 0.01).
# Our departure: each update's 40000 steps come from 320 envs × 125 steps, not from a few whole
# episodes. A leg step is latency-bound on a GPU (~80 µs a batched step whatever the lane count,
# BENCHMARKS.md), so 16 envs × 2500 steps would advance a seed ~20× slower for the same batch
# (estimated: 2·10⁸ steps ≈ 20 min a seed; with 320 envs a Brax PPO seed took 212 s on an H100);
# the 125-step segments end in the critic's bootstrap (GAE), as every PPO on long episodes does.
# TD3 gets the same 320 envs, and Table 7/8's update-to-data ratio: 100 gradient steps per
# 4000-step train interval = num_epochs 8 / num_envs 320.
_LEG_ENVS = 320
_LEG_LONG: dict[str, dict[str, Any]] = {
    "ppo": {"discounting": 0.99975, "gae_lambda": 0.9995, "entropy_cost": 0.0,
            # Brax: batch 80 × 4 minibatches sequences of 125 steps = 40000 steps per update
            "num_envs": _LEG_ENVS, "unroll_length": 125, "batch_size": 80, "num_minibatches": 4},
    "rejax_ppo": {"gamma": 0.99975, "gae_lambda": 0.9995, "ent_coef": 0.0,
                  "num_envs": _LEG_ENVS, "num_steps": 125, "num_minibatches": 4},  # 320 × 125
    "td3": {"gamma": 0.99975, "buffer_size": 2_000_000, "fill_buffer": 4000, "batch_size": 128,
            "num_envs": _LEG_ENVS, "num_epochs": 8},
    "trpo": {"gamma": 0.99975, "gae_lambda": 0.9995, "n_steps": 625},  # × 64 envs = 40000
}  # fmt: skip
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


def is_long_horizon_leg(env_name: str) -> bool:
    """Whether `env_name` is a 4 kHz leg (T = 8000: Table 8), not a 100 Hz test leg (Tables 5-7)."""
    return env_name.startswith("leg") and "100hz" not in env_name


def method_settings(method: str, env_name: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """Settings passed to a method's adapter on `env_name` (Table 3 or Table 8, then `overrides`).

    Raises:
      ValueError: unknown method.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    column = horizon_column(env_name)
    table = {} if column is None or method == "tdpo" else _TABLE3[method]
    tuned = _NLR.get(method, {}) if env_name.startswith("pendulum_nlr") else {}
    leg = _LEG_LONG.get(method, {}) if is_long_horizon_leg(env_name) else {}
    return {**{key: values[column] for key, values in table.items()}, **tuned, **leg, **overrides}


# What the adapters pass themselves (the budget, the env, the seed, our callbacks): not settings.
_SET_BY_ADAPTER = {
    "ppo": {"environment", "num_timesteps", "episode_length", "num_evals", "run_evals", "seed",
            "policy_params_fn", "network_factory", "progress_fn", "eval_env"},
    "trpo": {"self", "policy", "env", "seed", "device", "verbose", "_init_setup_model"},
    "rejax": {"env", "env_params", "eval_callback", "eval_freq", "total_timesteps",
              "skip_initial_evaluation", "actor", "critic"},
}  # fmt: skip


def method_option_names(method: str) -> set[str]:
    """The settings `--option METHOD.KEY=VALUE` may name: the library's own (read from its
    signature or config fields) and the adapter's DEFAULTS; TDPO's are checked by `for_env`.

    Raises:
      ImportError: the method's library is not installed (the [baselines] extra).
    """
    import dataclasses
    import inspect

    if method == "ppo":
        from brax.training.agents.ppo import train as ppo

        from tdpo_jax.baselines.brax_ppo import DEFAULTS

        names = set(inspect.signature(ppo.train).parameters) - _SET_BY_ADAPTER["ppo"]
        return names | set(DEFAULTS)
    if method == "trpo":
        from sb3_contrib import TRPO

        from tdpo_jax.baselines.sb3_trpo import DEFAULTS

        names = set(inspect.signature(TRPO.__init__).parameters) - _SET_BY_ADAPTER["trpo"]
        return names | set(DEFAULTS)
    if method in ("td3", "rejax_ppo"):
        from rejax import PPO, TD3

        from tdpo_jax.baselines.rejax_agents import PPO_DEFAULTS, TD3_DEFAULTS

        cls, defaults = (TD3, TD3_DEFAULTS) if method == "td3" else (PPO, PPO_DEFAULTS)
        names = {f.name for f in dataclasses.fields(cls)} - _SET_BY_ADAPTER["rejax"]
        kwargs = {"actor_kwargs", "critic_kwargs"} if method == "td3" else {"agent_kwargs"}
        return names | kwargs | set(defaults)
    raise ValueError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")


# Setting name → (check of its value, what is valid), for the names the libraries share; a
# library checks the rest itself, when it trains.
def _count(low: int) -> tuple[Any, str]:
    ok = lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= low  # noqa: E731
    return ok, f"an integer ≥ {low}"


def _real(ok: Any, valid: str) -> tuple[Any, str]:
    def check(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and ok(v)

    return check, valid


_POSITIVE = _real(lambda v: v > 0, "a finite number > 0")
_NON_NEGATIVE = _real(lambda v: v >= 0, "a finite number ≥ 0")
_DISCOUNT = _real(lambda v: 0 < v <= 1, "a number in (0, 1]")
_FRACTION = _real(lambda v: 0 <= v <= 1, "a number in [0, 1]")
OPTION_RANGES: dict[str, tuple[Any, str]] = {
    **{name: _POSITIVE for name in ("learning_rate", "reward_scaling", "target_kl")},
    **{name: _DISCOUNT for name in ("gamma", "discounting", "reward_normalization_discount")},
    **{name: _FRACTION for name in ("gae_lambda", "polyak", "tau")},
    **{name: _NON_NEGATIVE for name in (
        "clipping_epsilon", "clip_eps", "entropy_cost", "ent_coef", "vf_coef", "max_grad_norm",
        "exploration_noise", "target_noise", "target_noise_clip", "cg_damping",
        "line_search_shrinking_factor",
    )},
    **{name: _count(1) for name in (
        "num_envs", "n_envs", "n_steps", "unroll_length", "batch_size", "num_minibatches",
        "num_epochs", "num_steps", "buffer_size", "n_critic_updates", "num_updates_per_batch",
        "cg_max_steps", "line_search_max_iter", "policy_delay", "num_critics",
        "target_update_freq",
    )},
    "fill_buffer": _count(0),
}  # fmt: skip


def check_method_options(method: str, options: dict[str, Any]) -> None:
    """Refuses, before anything trains, a baseline setting whose name the method does not take
    or whose value is out of range (`OPTION_RANGES`).

    Raises:
      ValueError: naming `--option METHOD.KEY=VALUE` and what is valid.
      ImportError: the method's library is not installed.
    """
    if method == "tdpo" or not options:
        return
    known = method_option_names(method)
    unknown = sorted(set(options) - known)
    if unknown:
        raise ValueError(
            f"--option {method}.{unknown[0]}: {method} has no setting {unknown[0]!r}; valid: "
            f"{', '.join(sorted(known))}"
        )
    for name, value in options.items():
        ok, valid = OPTION_RANGES.get(name, (None, ""))
        if ok is not None and not ok(value):
            raise ValueError(f"invalid --option {method}.{name}={value!r}; valid: {valid}")
