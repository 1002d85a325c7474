"""A TrainState and a policy round-trip bit-exactly."""

import chex
import jax
from support.toy_envs import SmoothOscillator

from tdpo_jax.config import for_env
from tdpo_jax.policy import load_policy, save_policy
from tdpo_jax.rundir.checkpoint import load_train_state, save_train_state
from tdpo_jax.train import make_train


def test_train_state_and_policy_round_trip(tmp_path):
    env = SmoothOscillator(horizon=8, fixed_init=False)
    config, hparams = for_env(env, num_pairs=4, window=2, line_search_states=2)
    state, _ = make_train(env, config, 2)(jax.random.PRNGKey(0), hparams)
    save_train_state(tmp_path / "ckpt", state)
    restored = load_train_state(tmp_path / "ckpt", state)
    chex.assert_trees_all_equal_structs(restored, state)
    chex.assert_trees_all_equal_dtypes(restored, state)
    chex.assert_trees_all_equal(restored, state)  # bit-exact, leaf by leaf
    save_policy(tmp_path / "policy.npz", state.params)
    chex.assert_trees_all_equal(load_policy(tmp_path / "policy.npz"), state.params)
