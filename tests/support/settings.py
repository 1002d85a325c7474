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
