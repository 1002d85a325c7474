"""Our envs in Brax's registry (`brax.envs.get_environment`) and Brax PPO trained on one."""

import brax.envs
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tdpo_jax import envs
from tdpo_jax.baselines.brax_compat import device_put_replicated, ensure_device_put_replicated
from tdpo_jax.envs import brax_registry, registry


def test_every_name_is_in_brax_under_the_prefix():
    ours = {name for name in brax.envs._envs if name.startswith(brax_registry.BRAX_PREFIX)}
    assert ours == {brax_registry.BRAX_PREFIX + name for name in envs.registered()}
    assert "tdpo_jax/leg" in ours and "ant" in brax.envs._envs  # Brax's own are still there


def test_get_environment_passes_options_to_our_config():
    env = brax.envs.get_environment("tdpo_jax/pendulum_nlr_v1", dt=0.01, episode_length=1000)
    assert type(env.unwrapped) is type(envs.make("pendulum_nlr_v1"))
    assert (env.config.dt, env.config.episode_length) == (0.01, 1000)
    assert env.config.T_des == envs.make("pendulum_nlr_v1").config.T_des  # the variant's fields
    leg = brax.envs.get_environment("tdpo_jax/leg_100hz", pos_slider_init=(0.7, 0.7))
    assert (leg.config.outer_rate, leg.config.pos_slider_init) == (100, (0.7, 0.7))
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['nope'\] for pendulum"):
        brax.envs.get_environment("tdpo_jax/pendulum", nope=1)


def test_brax_built_env_steps_as_ours():
    ours, theirs = envs.make("pendulum_delay_2"), brax.envs.create("tdpo_jax/pendulum_delay_2")
    key, action = jax.random.PRNGKey(3), jnp.array([0.7])
    a = jax.jit(lambda k: ours.step(ours.step(ours.reset(k), action), action))(key)
    b = jax.jit(lambda k: theirs.step(theirs.step(theirs.reset(k), action), action))(key)
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.reward, b.reward)
    assert float(b.info["steps"]) == 2  # Brax's EpisodeWrapper counted the steps


def test_step_keeps_metric_keys_that_brax_wrappers_add():
    env = brax.envs.get_environment("tdpo_jax/pendulum")
    state = env.reset(jax.random.PRNGKey(0))
    state.metrics["reward"] = state.reward  # what Brax's EvalWrapper does after reset
    stepped = env.step(state, jnp.array([0.5]))
    assert set(stepped.metrics) == set(state.metrics)
    assert stepped.metrics["stand_up_reward"] != state.metrics["stand_up_reward"]


def test_later_registrations_reach_brax_and_clashes_are_refused(monkeypatch):
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    # our own entries (a reload of the package) are replaced, another package's are not
    brax_registry.register_with_brax("pendulum", registry.make)
    monkeypatch.setattr(brax.envs, "_envs", dict(brax.envs._envs))
    envs.register("pendulum_long", "tdpo_jax.envs.pendulum.env:Pendulum", episode_length=400)
    assert brax.envs.get_environment("tdpo_jax/pendulum_long").config.episode_length == 400
    brax.envs.register_environment("tdpo_jax/taken", brax.envs._envs["ant"])
    with pytest.raises(ValueError, match="Brax already has an environment named 'tdpo_jax/taken'"):
        envs.register("taken", "tdpo_jax.envs.pendulum.env:Pendulum")
    assert "taken" not in envs.registered()


def test_device_put_replicated_stacks_one_copy_per_device():
    tree = {"a": jnp.arange(3.0), "b": jnp.float32(2.0)}
    out = device_put_replicated(tree, jax.local_devices()[:1])
    assert out["a"].shape == (1, 3) and out["b"].shape == (1,)
    np.testing.assert_array_equal(out["a"][0], tree["a"])
    doubled = jax.pmap(lambda t: jax.tree.map(lambda x: 2 * x, t))(out)
    np.testing.assert_array_equal(doubled["a"][0], 2 * tree["a"])


def test_brax_ppo_trains_on_an_env_looked_up_by_name():
    from brax.training.agents.ppo import train as ppo

    ensure_device_put_replicated()
    env = brax.envs.get_environment("tdpo_jax/pendulum")
    reports = []
    make_policy, params, _ = ppo.train(
        environment=env,
        num_timesteps=1600,
        episode_length=env.config.episode_length,
        num_envs=8,
        batch_size=4,
        num_minibatches=2,
        unroll_length=10,
        num_updates_per_batch=1,
        num_evals=2,
        num_eval_envs=4,
        seed=0,
        progress_fn=lambda step, metrics: reports.append((step, dict(metrics))),
    )
    steps, last = reports[-1]
    assert steps >= 1600
    # one eval episode is 200 steps of gym's cost, each in [−(π² + 6.4 + 0.004), 0]
    episode_reward = float(last["eval/episode_reward"])
    assert -200 * (np.pi**2 + 6.404) <= episode_reward < 0
    action, _ = make_policy(params, deterministic=True)(env.reset(jax.random.PRNGKey(0)).obs, None)
    assert action.shape == (1,) and np.isfinite(action).all()
