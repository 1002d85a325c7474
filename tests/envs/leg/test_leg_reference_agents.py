"""The reference's own TDPO agents score on our `leg` what they scored on the reference simulator.

The reference logged a normalised discounted payoff of about −7.1 for its final agent (step
39,997,440,000) and about −72 for an early one (step 80,640,000) (docs/leg.md#reference-agents).
Over 256 initial states our env gives −7.16 ± 2.83 and −70.3 ± 10.7 (std over states;
experiments/results/reference_agents_gpu.json). With 8 states the mean's standard error is about 1.0
and 3.8, so the bands below are the logged values ± 4 standard errors: a simulator that differs in a
reward term, a delay or the noise moves the payoffs out of them: the early agent's payoff is mostly
constraint penalties (−58.5 of −70.3, 77% of steps violate one), the final one's the velocity
(−3.1), torque-smoothness (−1.9) and foot-offset (−1.6) terms
(experiments/results/validate_leg.json).
"""

import jax
import jax.numpy as jnp
import pytest
from support import REFERENCE_AGENTS

from tdpo_jax import envs
from tdpo_jax.evaluate import evaluate_policy
from tdpo_jax.policy import load_policy

AGENTS = REFERENCE_AGENTS
EPISODES = 8
BANDS = {
    "leg_4khz_step39997440000": (-7.1 - 4.0, -7.1 + 4.0),
    "leg_4khz_step80640000": (-72.0 - 15.0, -72.0 + 15.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("physics", ["fused", "mjx"])
@pytest.mark.parametrize("agent", sorted(BANDS))
def test_reference_agent_payoff_is_in_the_logged_band(agent, physics):
    path = AGENTS / f"{agent}.npz"
    env = envs.make("leg", physics=physics)
    defaults = env.tdpo_defaults
    stats = evaluate_policy(env, load_policy(path, jnp.float32), jax.random.PRNGKey(0), EPISODES,
                            defaults["horizon"], defaults["discount"])  # fmt: skip
    low, high = BANDS[agent]
    assert low < stats["normalized_discounted_payoff"] < high, stats
