"""Short training runs with the env defaults improve the payoff by a stated margin."""

import jax
import numpy as np

from tdpo_jax import envs
from tdpo_jax.config import for_env
from tdpo_jax.train import fit

# pendulum_nlr_v1 starts at payoff −5.39 (hanging still: all power out of band, offset missed by
# π/6). Within ~20 iterations TDPO learns to hold the offset (≈ −1.97, experiments/nlr_pendulum.py
# shows the later swing). A broken gradient, operator or step rule leaves the payoff near −5.4.
NLR_ITERATIONS = 30
NLR_MARGIN = 3.0


def test_tdpo_improves_the_nlr_pendulum_payoff():
    env = envs.make("pendulum_nlr_v1")
    config, hparams = for_env(env)
    _, rows = fit(env, config, hparams, jax.random.PRNGKey(0), NLR_ITERATIONS, chunk_size=10,
                  log=lambda _: None)  # fmt: skip
    payoffs = np.array([row["normalized_payoff"] for row in rows])
    assert np.all(np.isfinite(payoffs))
    assert payoffs[-1] - payoffs[0] > NLR_MARGIN, payoffs
    # Accepted steps never make the line search's own estimate worse: the payoff trend is upward.
    assert payoffs[-5:].mean() > payoffs[:5].mean()
