"""Where the leg's per-batched-step latency goes: the physics alone vs the whole env step.

The TDPO iteration on the 4 kHz leg is latency bound (docs/performance.md#what-bounds-an-iteration):
two sequential phases of T = 8000 batched steps at a few hundred lanes, where the GPU is far from
full and the time per step is kernel launches and host round trips, not arithmetic. This probe
times, at each lane count and MJX solver budget, a jitted `lax.scan` of
  * `physics`: the physics step alone (fixed ctrl): `mjx.step` per MJX solver budget
    (`--solvers iterations/ls_iterations`), or the fused physics per variant
    (`--fused iterations:loop`, e.g. 5:scan = 5 Newton iterations in a fori_loop), and
  * `env`: the whole `leg` env step under the greedy policy (what TDPO's rollouts run),
from landed states (`--settle-steps` untimed steps first, in whole scans of `--steps`), so the
contact solver is exercised. (The env scan compiles during the settle steps: its compile_s is ~0.)
Run it once per XLA_FLAGS setting (e.g. `--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL`,
which lets XLA capture the scan and solver loops as CUDA graphs); the JSON records the flags.

Usage:
  python experiments/latency_probe.py --lanes 216 504 4096 --solvers 8/4 6/3 --json probe.json
  python experiments/latency_probe.py --lanes 504 --solvers --fused 5:unrolled 5:scan --json f.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import jax

from tdpo_jax import envs
from tdpo_jax.bench import timed
from tdpo_jax.config import for_env
from tdpo_jax.iteration import init_train_state
from tdpo_jax.policy import apply_policy


def probe(env_name: str, label: str, options: dict, lanes: int, steps: int, settle: int,
          repeats: int, unroll: int) -> list[dict]:  # fmt: skip
    """Per-step latency of `physics` and `env` scans for one physics setting and lane count."""
    env = envs.make(env_name, **options)
    config, hparams = for_env(env)
    params = init_train_state(env, config, jax.random.PRNGKey(0), hparams).params

    def env_scan(states, length):
        def step(state, _):
            action = jax.vmap(lambda o: apply_policy(params, o))(state.obs)
            state = jax.vmap(env.step)(state, action)
            return state, state.reward

        return jax.lax.scan(step, states, None, length=length, unroll=unroll)

    def physics_scan(data, length):
        ctrl = jax.numpy.zeros(2, data.qpos.dtype)
        step = jax.vmap(lambda d: env.physics.step(d, ctrl, 1))
        return jax.lax.scan(lambda d, _: (step(d), d.qpos[:, 0]), data, None, length=length,
                            unroll=unroll)  # fmt: skip

    # The settle steps reuse the timed env scan (chunks of `steps`): one compile fewer.
    timed_env = jax.jit(lambda s: env_scan(s, steps))
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), lanes))
    for _ in range(-(-settle // steps)):
        states, _ = timed_env(states)
    rows = []
    for kind, fn, start in (
        ("physics", jax.jit(lambda d: physics_scan(d, steps)[1]), states.pipeline_state.data),
        ("env", lambda s: timed_env(s)[1], states),
    ):
        compile_s, run_s = timed(fn, start, repeats=repeats)
        rows.append({
            "env": env_name, "kind": kind, "setting": label, "options": options, "lanes": lanes,
            "steps": steps, "unroll": unroll, "compile_s": compile_s,
            "step_latency_us": 1e6 * run_s / steps, "env_steps_per_s": lanes * steps / run_s,
        })  # fmt: skip
        print(f"{kind:<8} {label:>18} {lanes:>6} lanes unroll {unroll}: "
              f"{rows[-1]['step_latency_us']:8.1f} µs/step  (compile {compile_s:.1f} s)",
              flush=True)  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="leg")
    parser.add_argument("--lanes", type=int, nargs="+", default=[504])
    parser.add_argument("--solvers", nargs="*", default=["8/4"],
                        help="MJX iterations/ls_iterations")  # fmt: skip
    parser.add_argument("--fused", nargs="*", default=[],
                        help="fused variants iterations:loop (unrolled or scan)")  # fmt: skip
    parser.add_argument(
        "--loops",
        nargs="+",
        default=["while"],
        choices=["while", "fixed"],
        help="LegConfig.solver_loop values",
    )
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--settle-steps", type=int, default=1600)
    parser.add_argument("--unroll", type=int, nargs="+", default=[1])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    settings = []  # (label, env options)
    for text in args.solvers:
        try:
            iterations, ls_iterations = (int(x) for x in text.split("/"))
        except ValueError:
            parser.error(f"--solvers takes iterations/ls_iterations like 8/4, got {text!r}")
        for loop in args.loops:
            settings.append((f"mjx {text} {loop}", {
                "physics": "mjx", "solver_iterations": iterations,
                "solver_ls_iterations": ls_iterations, "solver_loop": loop}))  # fmt: skip
    for text in args.fused:
        try:
            iterations, loop = text.split(":")
            options = {"physics": "fused", "fused_iterations": int(iterations), "fused_loop": loop}
        except ValueError:
            parser.error(f"--fused takes iterations:loop like 5:unrolled, got {text!r}")
        settings.append((f"fused {text}", options))
    device = jax.devices()[0]
    result = {"device": f"{device.platform}:{device.device_kind}", "jax": jax.__version__,
              "xla_flags": os.environ.get("XLA_FLAGS", ""), "rows": []}  # fmt: skip
    print(f"{result['device']} jax {result['jax']} XLA_FLAGS={result['xla_flags']!r}", flush=True)
    for label, options in settings:
        for lanes in args.lanes:
            for unroll in args.unroll:
                result["rows"] += probe(args.env, label, options, lanes, args.steps,
                                        args.settle_steps, args.repeats, unroll)  # fmt: skip
                if args.json:
                    args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
