"""Baselines from maintained libraries, trained on our envs and scored with our metric.

One module per library adapter, each with the same `train_*(env, seeds, env_steps, spec,
settings, num_evals, log) -> list[MethodRun]` shape:

* `brax_ppo`: Brax's PPO, same process and device, our env through the Brax interface;
* `rejax_agents`: rejax's TD3 and PPO, whole training vmapped over seeds;
* `sb3_trpo`: sb3-contrib's TRPO through `gymnasium_env.JaxVecEnv` over our jitted env;
* `tdpo_method`: TDPO itself, seeds vmapped, scored the same way.

`saved_policy` (the policy format with its action squash and scale) and `scoring` need no
extra; the adapters need `pip install -e ".[baselines]"`. `python -m tdpo_jax.compare` runs them.
"""
