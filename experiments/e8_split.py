"""E8 split (the paper's Fig. 10): wall seconds per 10⁶ state-action pairs per method and env, the
simulation apart from the rest (issue 17 item 5).

`python -m tdpo_jax.compare` records each run's wall clock: training and the scoring between its
chunks together (`experiments/compare_table.py` prints that total). This script splits it, timing
on the machine it runs on (so run it where the runs ran, in the same session: the split is a
difference of times, and a number measured on another card means nothing here):

* simulation: the run's env steps at the method's lane count (envs per seed × the seeds vmapped
  together) as a greedy rollout of a 64-64 tanh policy (the actor size of every method), one
  compiled, vmapped `lax.scan`: env step and policy forward, what every method's sampling runs;
* scoring: the run's evaluations (`len(curve)`), each `episodes × seeds` lanes for the scoring
  horizon, timed the same way;
* the rest = wall − simulation − scoring: the optimisation (gradients, CG, replay sampling), the
  library's own loop and host round trips (sb3's Python round trip per vector step lands here, not
  in simulation) and the compiles.

Each latency is the fastest of `repeats` timed scans: on a shared machine, noise only ever adds
time (two medians of 3 minutes apart on the 2-core dev machine differed by up to 50 %), so the
fastest is the steadiest estimate of the simulation's cost and the rest an upper bound on the
non-simulation share.

    python experiments/e8_split.py experiments/results/compare/e6_none [DIR…] --json e8.json
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import tyro

from tdpo_jax.bench import greedy_rollout
from tdpo_jax.compare import make_env
from tdpo_jax.policy import init_policy


@dataclasses.dataclass(frozen=True)
class Args:
    dirs: tyro.conf.Positional[tuple[Path, ...]]
    """compare output directories (the runs' JSON)."""
    steps: int = 200
    """Steps of each timed rollout (latency = its time / steps)."""
    settle_steps: int = 0
    """Untimed steps before it (e.g. 1600 lets the 4 kHz leg land first)."""
    repeats: int = 7
    """Timed repeats; the fastest is used (module docstring)."""
    json: Path | None = None
    """Also write the rows here."""


def lanes_of(record: dict) -> int:
    """Lanes the method's sampling steps at once: envs per seed × the seeds vmapped together."""
    settings, seeds = record["settings"], record["seeds_in_batch"]
    if record["method"] == "tdpo":  # one base per K branches: N + N/K rollouts a seed
        per_seed = settings["num_pairs"] * (1 + 1 / settings["branches_per_base"])
    else:
        per_seed = settings.get("num_envs", settings.get("n_envs", 1))
    return max(1, round(per_seed)) * seeds


@functools.cache
def step_latency_s(env_name: str, env_options: tuple[str, ...], lanes: int, args: Args) -> float:
    """Seconds per batched greedy step of `lanes` lanes of the env (module docstring)."""
    env = make_env(env_name, env_options)
    params = init_policy(jax.random.PRNGKey(0), env.observation_size, env.action_size)
    scan, states = greedy_rollout(env, params, lanes, args.settle_steps)
    # the final states too: where the reward does not depend on the state (Brax's
    # inverted_pendulum pays 1 a step), XLA would otherwise drop the physics as dead code
    run = jax.jit(lambda s: jax.tree.map(jnp.sum, scan(s, args.steps)))
    jax.block_until_ready(run(states))  # compile
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        jax.block_until_ready(run(states))
        times.append(time.perf_counter() - start)
    return min(times) / args.steps


def split(directory: Path, args: Args) -> list[dict]:
    """One row per method of `directory`: seconds per 10⁶ pairs in all, simulated, scoring, rest."""
    records = [json.loads(p.read_text()) for p in sorted(directory.glob("*_seed*.json"))]
    here = jax.devices()[0].device_kind
    elsewhere = sorted({r["device"] for r in records} - {here})
    if elsewhere:  # a split needs the simulation timed on the runs' own device kind
        print(f"skipped {directory}: its runs ran on {elsewhere}, this is {here!r}")
        return []
    rows = []
    for method in dict.fromkeys(r["method"] for r in records):
        runs = [r for r in records if r["method"] == method]
        first = runs[0]
        vmapped = first["seeds_in_batch"] > 1
        wall = (
            max(r["wall_time_s"] for r in runs) if vmapped else sum(r["wall_time_s"] for r in runs)
        )
        pairs = sum(r["env_steps"] for r in runs)
        options = tuple(first["env_options"] or ())
        lanes = lanes_of(first)
        sampled = step_latency_s(first["env"], options, lanes, args) * pairs / lanes
        scoring = first["scoring"]
        batch = first["seeds_in_batch"]  # the seeds scored together
        evals = sum(len(r["curve_wall_s"]) for r in runs) / batch
        score_lanes = scoring["episodes"] * batch
        scored = (
            evals * scoring["horizon"] * step_latency_s(first["env"], options, score_lanes, args)
        )
        per_m = 1e6 / pairs
        rows.append({
            "dir": str(directory), "env": first["env"], "method": method, "seeds": len(runs),
            "device": first["device"], "lanes": lanes, "pairs": pairs, "wall_s": wall,
            "s_per_M": wall * per_m, "simulation_s_per_M": sampled * per_m,
            "scoring_s_per_M": scored * per_m, "rest_s_per_M": (wall - sampled - scored) * per_m,
        })  # fmt: skip
    return rows


def main() -> None:
    args = tyro.cli(Args)
    rows = [row for directory in args.dirs for row in split(directory, args)]
    print(f"device here: {jax.devices()[0].device_kind}; the runs' own device is in each row")
    print("| env | method | seeds | lanes | device of the runs | s / 10⁶ pairs | simulation | "
          "scoring | rest (optimisation, loop, compile) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| `{r['env']}` | {r['method']} | {r['seeds']} | {r['lanes']} | {r['device']} | "
            f"{r['s_per_M']:.3g} | {r['simulation_s_per_M']:.3g} | {r['scoring_s_per_M']:.3g} | "
            f"{r['rest_s_per_M']:.3g} |"
        )
    if args.json:
        timing = {"device": jax.devices()[0].device_kind, "steps": args.steps,
                  "settle_steps": args.settle_steps, "repeats": args.repeats}  # fmt: skip
        args.json.write_text(json.dumps({"timing": timing, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
