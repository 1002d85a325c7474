"""Validation of the MJX leg against the reference (issue 3): figures and JSON in results/.

1. MJX vs MuJoCo's C engine (float64, env's default solver budget vs the converged C solver):
   two open-loop torque sequences with ground impact over 8000 steps; max |Δqpos|, |Δqvel| after
   2000 / 4000 / 8000 steps -> leg_mjx_vs_c.png.
2. The motor model's check table (docs/leg.md#dyno-saturation): every cell, ours vs the
   reference's, and the saturation curves -> leg_motor_check.png.
3. The reference agents on `leg` (float32, as the trainer runs): normalised discounted payoff over
   `--episodes` seed-0 initial states, with the per-term breakdown of the reward (each term's
   normalised discounted sum; their sum is the payoff) and the constraint-violation frequency, and
   the final agent's first episode -> leg_reference_agent.png.

Usage: python experiments/validate_leg.py [--episodes 16] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# MuJoCo's C engine as the reference is test support (tests/support/leg_c_engine.py).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from support import leg_c_engine as ce  # noqa: E402

from tdpo_jax import envs  # noqa: E402
from tdpo_jax.envs.leg.motor import dyno_saturation  # noqa: E402
from tdpo_jax.envs.leg.reward import reward_terms  # noqa: E402
from tdpo_jax.evaluate import plot_episode  # noqa: E402
from tdpo_jax.policy import apply_policy, load_policy  # noqa: E402

AGENTS = Path(__file__).resolve().parents[1] / "experiments" / "reference_agents"
REFERENCE_PAYOFF = {"leg_4khz_step39997440000": -7.1, "leg_4khz_step80640000": -72.0}
# The reference's check table (docs/leg.md#dyno-saturation): rows |ω| (rad/s), columns commanded
# torque (N·m; last is "≥ 10")
TABLE_OMEGA, TABLE_TORQUE = [0.0, 20.0, 30.0, 40.0], [0.0, 0.5, 1.0, 2.0, 5.0, 8.0, 10.0]
TABLE = [
    [-0.248, 0.299, 0.833, 1.869, 4.814, 7.673, 9.402],
    [0.014, 0.490, 0.954, 1.849, 4.362, 6.738, 8.131],
    [-0.030, 0.411, 0.839, 1.663, 3.960, 5.312, 5.312],
    [-0.192, 0.213, 0.606, 1.361, 1.855, 1.855, 1.855],
]
JOINTS = ("slider z (m)", "θ hip (rad)", "θ knee (rad)")


def physics_vs_c(out: Path, physics: str, steps: int = 8000) -> dict:
    """The env's physics backend (`physics`: "mjx" or "fused") against the C engine, two drops."""
    with jax.enable_x64(True):
        env = envs.make("leg", physics=physics)
        model, ref = env.mj_model, ce.c_engine_reference(env.mj_model)
        results, fig = {}, plt.figure(figsize=(13, 7))
        axes = fig.subplots(2, 3)
        time = np.arange(steps + 1) * model.opt.timestep
        for seed in (0, 1):
            qpos0, qvel0 = np.array(ce.DROP_QPOS), np.zeros(3)
            ctrls = ce.drop_torques(steps, model.opt.timestep, seed)
            c_qpos, c_qvel, ncon = ce.c_engine_trajectory(ref, qpos0, qvel0, ctrls)
            j_qpos, j_qvel = ce.backend_trajectory(env.physics, qpos0, qvel0, ctrls)
            dq, dv = np.abs(j_qpos - c_qpos).max(1), np.abs(j_qvel - c_qvel).max(1)
            results[f"seed{seed}"] = {
                "first_contact_step": int(np.argmax(ncon > 0)),
                "contact_steps": int(np.sum(ncon > 0)),
                **{f"max_abs_qpos_{n}": float(dq[: n + 1].max()) for n in (2000, 4000, steps)},
                **{f"max_abs_qvel_{n}": float(dv[: n + 1].max()) for n in (2000, 4000, steps)},
            }
            for j in range(3):
                axes[0, j].plot(
                    time, c_qpos[:, j], lw=2.5, alpha=0.5, label=f"C engine, seed {seed}"
                )
                axes[0, j].plot(time, j_qpos[:, j], "--", lw=1, label=f"{physics}, seed {seed}")
                axes[0, j].set_ylabel(JOINTS[j])
            axes[1, 0].semilogy(time, np.maximum(dq, 1e-17), label=f"max |Δqpos|, seed {seed}")
            axes[1, 1].semilogy(time, np.maximum(dv, 1e-17), label=f"max |Δqvel|, seed {seed}")
            axes[1, 2].plot(time[1:], ncon, label=f"contacts, seed {seed}")
        axes[1, 2].set_ylabel("C engine contacts")
        for ax in axes.flat:
            ax.set_xlabel("time (s)")
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
        opt = model.opt
        if physics == "mjx":
            results["solver"] = [int(opt.iterations), int(opt.ls_iterations), float(opt.tolerance)]
            budget = f"iterations {opt.iterations}, ls {opt.ls_iterations}, tol {opt.tolerance:g}"
        else:
            results["fused_iterations"] = env.config.fused_iterations
            budget = f"{env.config.fused_iterations} exact Newton iterations"
        fig.suptitle(f"{physics} ({budget}) vs MuJoCo C engine (100/50/1e-8), float64")
        fig.tight_layout()
        fig.savefig(out / f"leg_{physics}_vs_c.png", dpi=100)
        plt.close(fig)
        return results


def motor_check(out: Path) -> dict:
    with jax.enable_x64(True):
        omega = np.repeat(np.array(TABLE_OMEGA)[:, None], len(TABLE_TORQUE), 1)
        torque = np.repeat(np.array(TABLE_TORQUE)[None], len(TABLE_OMEGA), 0)
        ours = np.asarray(dyno_saturation(jnp.asarray(torque), jnp.asarray(omega)))
        error = np.abs(ours - np.array(TABLE))
        fig, ax = plt.subplots(figsize=(7, 4.5))
        command = np.linspace(-12, 12, 2401)
        for w in TABLE_OMEGA:
            curve = dyno_saturation(jnp.asarray(command), jnp.full_like(jnp.asarray(command), w))
            line = ax.plot(command, np.asarray(curve), label=f"|ω| = {w:g} rad/s")[0]
            row = TABLE[TABLE_OMEGA.index(w)]
            ax.plot(TABLE_TORQUE, row, "o", mfc="none", color=line.get_color())
        ax.set_xlabel("requested torque (N·m)")
        ax.set_ylabel("applied torque (N·m)")
        ax.set_title("dyno saturation; circles: the reference's check table")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "leg_motor_check.png", dpi=100)
        plt.close(fig)
    return {"max_abs_error": float(error.max()), "ours": ours.round(4).tolist(), "spec": TABLE}


@functools.partial(jax.jit, static_argnums=(0, 1, 4))
def _episode_terms(env, names, params, keys, horizon):
    """Per episode: normalised discounted sums of the reward and its terms `names`, and the
    fraction of steps whose (delayed) reward is the constraint penalty."""
    discount = env.tdpo_defaults["discount"]

    def one(key):
        def step(carry, t):
            state, sums = carry
            state = env.step(state, apply_policy(params, state.obs))
            values = jnp.stack([state.reward] + [state.metrics[n] for n in names])
            return (state, sums + discount**t * values), state.metrics["reward/penalty"] < 0

        zeros = jnp.zeros(1 + len(names))
        (_, sums), violated = jax.lax.scan(step, (env.reset(key), zeros), jnp.arange(horizon))
        return sums * (1 - discount) / (1 - discount**horizon), jnp.mean(violated)

    return jax.vmap(one)(keys)


def reference_agents(out: Path, episodes: int) -> dict:
    env = envs.make("leg")
    horizon = env.tdpo_defaults["horizon"]
    keys = jax.random.split(jax.random.PRNGKey(0), episodes)  # as `tdpo_jax.evaluate --seed 0`
    names = tuple(f"reward/{n}" for n in reward_terms(env.config))
    results = {}
    for name, logged in REFERENCE_PAYOFF.items():
        params = load_policy(AGENTS / f"{name}.npz", jnp.float32)
        sums, violated = _episode_terms(env, names, params, keys, horizon)
        sums, violated = np.asarray(sums, np.float64), np.asarray(violated, np.float64)
        results[name] = {
            "reference_logged_payoff": logged,
            "normalized_discounted_payoff": float(sums[:, 0].mean()),
            "normalized_discounted_payoff_std": float(sums[:, 0].std()),
            "normalized_discounted_payoff_min": float(sums[:, 0].min()),
            "normalized_discounted_payoff_max": float(sums[:, 0].max()),
            "term_means": {
                n.removeprefix("reward/"): float(sums[:, 1 + i].mean()) for i, n in enumerate(names)
            },  # fmt: skip
            "violation_fraction_of_steps": float(violated.mean()),
            "episodes": episodes,
        }
        print(name, json.dumps(results[name]), flush=True)
    final = load_policy(AGENTS / "leg_4khz_step39997440000.npz", jnp.float32)
    plot_episode(env, final, keys[0], horizon, out / "leg_reference_agent.png")
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=16, help="initial states per agent")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    parser.add_argument("--skip", nargs="*", default=[],
                        choices=["c_engine", "c_engine_fused", "motor", "agents"])  # fmt: skip
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "validate_leg.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    for name, run in (("motor", lambda: motor_check(args.out)),
                      ("c_engine", lambda: physics_vs_c(args.out, "mjx")),
                      ("c_engine_fused", lambda: physics_vs_c(args.out, "fused")),
                      ("agents", lambda: reference_agents(args.out, args.episodes))):  # fmt: skip
        if name not in args.skip:
            results[name] = run()
            print(name, "done", flush=True)
            path.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
