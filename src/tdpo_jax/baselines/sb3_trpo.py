"""sb3-contrib's TRPO (PyTorch, CPU) on our envs through `JaxVecEnv`.

The policy is sb3's `MlpPolicy` (64-64 tanh, as the reference's stable-baselines), its actor
initialised with TDPO's initial policy (paper C.1). sb3's deterministic action is the Gaussian
mean clipped to the action box [−1, 1], so the saved policy has squash 'clip' and scale β.
Seeds run one after the other.
"""

from __future__ import annotations

import time
from typing import Any

import jax
import numpy as np
from brax.envs.base import Env

from tdpo_jax.baselines.common import Log, MethodRun, layers_of, paper_init, params_from_layers
from tdpo_jax.baselines.saved_policy import identity_transform
from tdpo_jax.baselines.scoring import action_bound, make_scorer, transform_arrays
from tdpo_jax.policy import Params
from tdpo_jax.scoring import Scoring

# Table 3 (1x) where it gives a value, sb3-contrib's defaults otherwise. 64 envs × 16 steps =
# Table 3's sampling batch 1024 (more envs than its 4 workers: sb3 pays a Python round trip per
# vector step, so 64 envs run ~4x faster than 16 on this CPU at the same batch).
DEFAULTS: dict[str, Any] = {
    "n_envs": 64,
    "n_steps": 16,
    "batch_size": 128,  # Table 3: value batch 128
    "gamma": 0.99,
    "gae_lambda": 0.98,
    # Table 6's 3 value iterations per update (sb3-contrib's default is 10): its critic's Adam
    # steps were 2/3 of the update time on this CPU (cProfile), and Table 3 does not name it.
    "n_critic_updates": 3,
}


def sb3_actor_to_mlp(policy: Any) -> Params:
    """Our layout of an sb3 `ActorCriticPolicy`'s actor (torch Linear is already W x + b)."""
    import torch

    linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    linears.append(policy.action_net)
    return params_from_layers(
        [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in linears]
    )


def _set_paper_init(policy: Any, key: jax.Array, obs_size: int, act: int) -> None:
    import torch

    linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    linears.append(policy.action_net)
    with torch.no_grad():
        for module, layer in zip(linears, layers_of(paper_init(key, obs_size, act)), strict=True):
            module.weight.copy_(torch.tensor(np.array(layer["weight"])))
            module.bias.copy_(torch.tensor(np.array(layer["bias"])))


def train_sb3_trpo(
    env: Env, seeds: list[int], env_steps: int, spec: Scoring, settings: dict[str, Any],
    num_evals: int, log: Log,
) -> list[MethodRun]:  # fmt: skip
    """One sb3-contrib TRPO per seed for `env_steps` steps, scored `num_evals` times."""
    options = {**DEFAULTS, **settings}
    transform = identity_transform(env.observation_size, env.action_size, action_bound(env))
    transform = transform._replace(squash="clip")
    score = jax.jit(make_scorer(env, spec, "clip"))
    arrays = transform_arrays(transform)
    runs = []
    for seed in seeds:
        runs.append(_train_one(env, seed, env_steps, options, num_evals, score, arrays, log))
        runs[-1].transform = transform
    return runs


def _train_one(env, seed, env_steps, options, num_evals, score, arrays, log) -> MethodRun:
    from sb3_contrib import TRPO
    from stable_baselines3.common.callbacks import BaseCallback

    from tdpo_jax.baselines.gymnasium_env import JaxVecEnv

    kwargs = {k: v for k, v in options.items() if k != "n_envs"}
    vec_env = JaxVecEnv(env, options["n_envs"], seed)
    model = TRPO("MlpPolicy", vec_env, seed=seed, device="cpu", verbose=0, **kwargs)
    _set_paper_init(model.policy, jax.random.PRNGKey(seed), env.observation_size, env.action_size)
    every = max(env_steps // num_evals, 1)
    curve: list[tuple[int, float, float]] = []
    start = time.perf_counter()

    def record(steps: int) -> None:
        payoff = float(score(sb3_actor_to_mlp(model.policy), arrays))
        curve.append((steps, payoff, time.perf_counter() - start))
        log(f"trpo seed {seed}: {steps:.4g} steps, payoff {payoff:+.4f}")

    class Scorer(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            # A rollout starts after the update on all steps so far; scores fall on the first
            # sampling batch past each mark.
            if self.num_timesteps >= len(curve) * every:
                record(self.num_timesteps)

    model.learn(total_timesteps=env_steps, callback=Scorer())  # scores 0 steps at its start
    record(model.num_timesteps)  # after the last update
    steps, payoffs, walls = (list(x) for x in zip(*curve, strict=True))
    return MethodRun(
        method="trpo", seed=seed, env_steps=steps[-1], final_payoff=payoffs[-1],
        curve_env_steps=steps, curve_payoff=payoffs, curve_wall_s=walls,
        wall_time_s=time.perf_counter() - start, params=sb3_actor_to_mlp(model.policy),
        transform=None, settings={"library": "sb3-contrib", **options},
    )  # fmt: skip
