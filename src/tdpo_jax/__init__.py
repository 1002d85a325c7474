"""tdpo_jax: Truly Deterministic Policy Optimization as one compiled JAX program.

import jax
from tdpo_jax import envs, for_env, fit
env = envs.make("pendulum_nlr_v1")
config, hparams = for_env(env)
state, rows = fit(env, config, hparams, jax.random.PRNGKey(0), num_iterations=100)

Every public function takes the env first, then the static config, then the hyper-parameters.
"""

import contextlib as _contextlib
import io as _io

# mujoco.mjx prints "Failed to import warp" on import without warp-lang (Brax imports it). MJX runs
# its JAX implementation here, never Warp (the bench steps MuJoCo Warp itself:
# tdpo_jax.bench.warp_peer), so the line is noise in every program that imports us.
with _contextlib.redirect_stdout(_io.StringIO()):
    import mujoco.mjx  # noqa: F401

from tdpo_jax.cg import CGInfo, conjugate_gradient  # noqa: E402
from tdpo_jax.config import HParams, TDPOConfig, for_env  # noqa: E402
from tdpo_jax.devine import DeVineBatch  # noqa: E402
from tdpo_jax.iteration import (  # noqa: E402
    IterationMetrics,
    TrainState,
    init_train_state,
    make_iteration,
)
from tdpo_jax.policy import apply_policy, init_policy, load_policy, save_policy  # noqa: E402
from tdpo_jax.surrogate import devine_gradient  # noqa: E402
from tdpo_jax.train import fit, make_train  # noqa: E402

__all__ = [
    "CGInfo",
    "DeVineBatch",
    "HParams",
    "IterationMetrics",
    "TDPOConfig",
    "TrainState",
    "apply_policy",
    "conjugate_gradient",
    "devine_gradient",
    "fit",
    "for_env",
    "init_policy",
    "init_train_state",
    "load_policy",
    "make_iteration",
    "make_train",
    "save_policy",
]
