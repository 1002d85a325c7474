"""Our jitted Brax env as a vectorised env with gymnasium spaces (stable-baselines3's `VecEnv`).

All `num_envs` copies step in one jitted, vmapped call; an episode that ends (our envs raise
`done` at their last step) is reset inside the same call from a fresh key, and the last
observation goes to `infos[i]["terminal_observation"]` with `TimeLimit.truncated` set, which is
what gymnasium's `TimeLimit` plus sb3's `DummyVecEnv` report for a time-limit end (so sb3
bootstraps the value there, as it would on gym's Pendulum). Actions arrive in [−1, 1] and are
scaled to the env's bound β by `PolicyTransformEnv`.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from tdpo_jax.baselines.saved_policy import PolicyTransformEnv, identity_transform
from tdpo_jax.baselines.scoring import action_bound


def _auto_reset_step(
    env: Env, states: State, actions: jax.Array, keys: jax.Array
) -> tuple[State, jax.Array, jax.Array, jax.Array]:
    """(states to continue from, last observations, rewards, dones) for a batch of envs."""
    stepped = jax.vmap(env.step)(states, actions)
    fresh = jax.vmap(env.reset)(keys)
    done = stepped.done > 0

    def pick(new: jax.Array, old: jax.Array) -> jax.Array:
        return jnp.where(done.reshape(done.shape + (1,) * (old.ndim - 1)), new, old)

    return jax.tree.map(pick, fresh, stepped), stepped.obs, stepped.reward, done


class JaxVecEnv(VecEnv):
    """`num_envs` copies of a Brax env for sb3; actions in [−1, 1]."""

    def __init__(self, env: Env, num_envs: int, seed: int) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be ≥ 1, got {num_envs}")
        self._env = PolicyTransformEnv(
            env, identity_transform(env.observation_size, env.action_size, action_bound(env))
        )
        self._key = jax.random.PRNGKey(seed)
        self._reset_fn = jax.jit(jax.vmap(self._env.reset))
        self._step_fn = jax.jit(lambda s, a, k: _auto_reset_step(self._env, s, a, k))
        self._states: State | None = None
        self._actions: np.ndarray | None = None
        obs_space = gymnasium.spaces.Box(-np.inf, np.inf, (env.observation_size,), np.float32)
        act_space = gymnasium.spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)
        super().__init__(num_envs, obs_space, act_space)

    def _next_keys(self) -> jax.Array:
        self._key, sub = jax.random.split(self._key)
        return jax.random.split(sub, self.num_envs)

    def reset(self) -> np.ndarray:
        self._states = self._reset_fn(self._next_keys())
        return np.array(self._states.obs, np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, np.float32).reshape(self.num_envs, -1)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        if self._states is None:
            raise RuntimeError("call reset() before step()")
        self._states, last_obs, reward, done = self._step_fn(
            self._states, jnp.asarray(self._actions), self._next_keys()
        )
        # Writable copies: sb3 adds bootstrapped values into the reward array in place.
        obs = np.array(self._states.obs, np.float32)
        done = np.array(done)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i] = {
                "terminal_observation": np.asarray(last_obs[i], np.float32),
                "TimeLimit.truncated": True,
            }
        return obs, np.array(reward, np.float32), done, infos

    def close(self) -> None:
        self._states = None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        value = None if attr_name == "render_mode" else getattr(self._env, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"JaxVecEnv has no settable per-env attribute {attr_name!r}")

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list:
        raise AttributeError(f"JaxVecEnv has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
