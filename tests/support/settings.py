"""Small TDPO settings for the toy envs: a few pairs, a short window and few line-search states,
so that a test's program compiles and runs in seconds (scales suited to `toy_envs`)."""

SMALL = dict(
    num_pairs=4,
    window=2,
    line_search_states=2,
    init_exploration_std=0.3,
    wasserstein_coef=1.0,
    trust_region_radius=100.0,
)


def checkpointed_pendulum_run(run_dir, iterations):
    """Trains a tiny pendulum run (T = 20, 4 pairs) into `run_dir` with a checkpoint after every
    iteration; returns the run's summary."""
    from tdpo_jax import envs
    from tdpo_jax.config import for_env
    from tdpo_jax.train.options import RunOptions
    from tdpo_jax.train.run import run_training

    env = envs.make("pendulum")
    config, hparams = for_env(env, horizon=20, num_pairs=4, line_search_states=2)
    options = RunOptions(log=(), checkpoint_every=1, chunk_size=1)
    _, summary = run_training(
        env, config, hparams, seed=0, env_name="pendulum", num_iterations=iterations,
        run_dir=run_dir, options=options,
    )  # fmt: skip
    return summary
