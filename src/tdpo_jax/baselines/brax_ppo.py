"""Brax's PPO (`brax.training.agents.ppo`) on our envs, in the same process and on the same device.

Our env goes in through the Brax interface, wrapped so that PPO acts in [−1, 1] (scaled to the
env's action bound β). Brax's policy is a tanh-Normal: its deterministic action is
β·tanh(loc), loc being the first half of the MLP's output, so the saved policy is our MLP with
that half of the output layer and squash 'tanh'. The policy is initialised with ours (paper
C.1: 64-64 tanh, Xavier, small output gain); the value net is a 64-64 tanh MLP (the
reference's stable-baselines default) instead of Brax's 5×256 swish.

Seeds run one after the other (Brax's PPO is a host loop over jitted epochs, not vmappable).
"""

from __future__ import annotations

import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env

from tdpo_jax.baselines.brax_compat import ensure_device_put_replicated
from tdpo_jax.baselines.common import (
    PAPER_HIDDEN,
    Log,
    MethodRun,
    layers_of,
    paper_init,
    params_from_layers,
)
from tdpo_jax.baselines.saved_policy import PolicyTransform, PolicyTransformEnv, identity_transform
from tdpo_jax.baselines.scoring import action_bound, make_scorer, transform_arrays
from tdpo_jax.policy import Params
from tdpo_jax.scoring import Scoring

# Library defaults we keep unless a setting overrides them are Brax's; these are the ones we set.
DEFAULTS: dict[str, Any] = {
    "num_envs": 16,
    "unroll_length": 16,  # Table 3 (1x): sampling batch 256 = 16 envs × 16 steps
    "batch_size": 4,  # × unroll 16 = optimisation batch 64 (Table 3)
    "num_minibatches": 4,  # 4 × 64 = 256 steps per update
    "discounting": 0.99,
    "gae_lambda": 0.95,
    "reward_scaling": 1.0,
    "normalize_observations": False,
}


def brax_policy_to_mlp(policy_params: Any, action_size: int) -> Params:
    """Our layout of a Brax tanh-Normal policy MLP: its `loc` half of the output layer."""
    layers = policy_params["params"]
    names = sorted(layers, key=lambda n: int(n.split("_")[-1]))
    pairs = [(np.asarray(layers[n]["kernel"]).T, np.asarray(layers[n]["bias"])) for n in names]
    weight, bias = pairs[-1]
    pairs[-1] = (weight[:action_size], bias[:action_size])
    return params_from_layers(pairs)


def _network_factory(obs_size: int, action_size: int, **kwargs: Any):
    """Brax's PPO networks, 64-64 tanh, with the policy initialised by `paper_init`."""
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.networks import FeedForwardNetwork
    from flax import linen

    nets = ppo_networks.make_ppo_networks(
        obs_size, action_size, policy_hidden_layer_sizes=PAPER_HIDDEN,
        value_hidden_layer_sizes=PAPER_HIDDEN, activation=linen.tanh, **kwargs,
    )  # fmt: skip

    width = obs_size if isinstance(obs_size, int) else int(obs_size[-1])  # Brax passes (obs,)

    def init(key: jax.Array) -> Any:
        ours = paper_init(key, width, 2 * action_size)
        return {
            "params": {
                f"hidden_{i}": {"kernel": layer["weight"].T, "bias": layer["bias"]}
                for i, layer in enumerate(layers_of(ours))
            }
        }

    policy = FeedForwardNetwork(init=init, apply=nets.policy_network.apply)
    return ppo_networks.PPONetworks(
        policy_network=policy,
        value_network=nets.value_network,
        parametric_action_distribution=nets.parametric_action_distribution,
    )


def train_brax_ppo(
    env: Env, seeds: list[int], env_steps: int, spec: Scoring, settings: dict[str, Any],
    num_evals: int, log: Log,
) -> list[MethodRun]:  # fmt: skip
    """One Brax PPO per seed for `env_steps` steps, scored with our metric `num_evals` times."""
    from brax.training.agents.ppo import train as ppo

    ensure_device_put_replicated()
    options = {**DEFAULTS, **settings}
    bound = action_bound(env)
    train_env = PolicyTransformEnv(
        env, identity_transform(env.observation_size, env.action_size, bound)
    )
    runs = []
    for seed in seeds:
        runs.append(_train_one(ppo, env, train_env, seed, env_steps, spec, options, num_evals, log))
    return runs


def _train_one(ppo, env, train_env, seed, env_steps, spec, options, num_evals, log) -> MethodRun:
    curve: list[tuple[int, float, float]] = []
    final: dict[str, Any] = {}
    score = jax.jit(make_scorer(env, spec, "tanh"))
    start = time.perf_counter()

    def transform_of(normalizer: Any) -> PolicyTransform:
        ident = identity_transform(env.observation_size, env.action_size, action_bound(env))
        if not options["normalize_observations"]:
            return ident._replace(squash="tanh")
        return ident._replace(
            squash="tanh",
            obs_mean=jnp.asarray(normalizer.mean),
            obs_std=jnp.asarray(normalizer.std),
        )

    def on_params(step: int, _make_policy: Any, params: Any) -> None:
        normalizer, policy_params = params[0], params[1]
        mlp = brax_policy_to_mlp(policy_params, env.action_size)
        transform = transform_of(normalizer)
        payoff = float(score(mlp, transform_arrays(transform)))
        curve.append((int(step), payoff, time.perf_counter() - start))
        final.update(params=mlp, transform=transform)
        log(f"ppo seed {seed}: {step:.4g} steps, payoff {payoff:+.4f}")

    ppo_kwargs = {k: v for k, v in options.items() if k != "network"}
    ppo.train(
        environment=train_env, num_timesteps=env_steps, episode_length=spec.horizon,
        num_evals=num_evals + 1, run_evals=False, seed=seed, policy_params_fn=on_params,
        network_factory=_network_factory,
        **ppo_kwargs,
    )  # fmt: skip
    steps, payoffs, walls = (list(x) for x in zip(*curve, strict=True))
    return MethodRun(
        method="ppo", seed=seed, env_steps=steps[-1], final_payoff=payoffs[-1],
        curve_env_steps=steps, curve_payoff=payoffs, curve_wall_s=walls,
        wall_time_s=time.perf_counter() - start, params=final["params"],
        transform=final["transform"], settings={"library": "brax", **options},
    )  # fmt: skip
