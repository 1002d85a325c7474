"""`python -m tdpo_jax.bench`: raw env ceilings, TDPO phase times and Brax PPO, in one run.

Every figure is measured in this one process on one device (the `--devices` rows aside), so the
ratios (training over the raw env ceiling, TDPO over Brax PPO, S seeds over one) compare like with
like (docs/performance.md#how-speed-is-reported):

* raw env: a vmapped `lax.scan` of greedy policy steps, per env × solver setting × lane count;
  throughput = lanes·steps/time, latency = time per batched step; the same by the rollout
  kernel, and for the leg MuJoCo Warp stepping its model (the physics alone,
  `tdpo_jax.bench.warp_peer`);
* TDPO: one iteration split into DeVine sampling, surrogate + CG, line search and explorer update
  (each phase jitted on its own), the whole iteration as the training chunk runs it, its compile
  time, the training env_steps/s and its ratio to the raw ceiling at the sampling lane count
  (N + N/K: 2N for the reference's one base per pair);
* S seeds vmapped as one sweep: env_steps/s against one seed;
* with `--devices`, the sweep and one run on several local devices (`tdpo_jax.bench.devices`);
* Brax PPO (`brax.training.agents.ppo`) env steps/s on the same env;
* peak device memory where the backend reports it.
Times are medians over `--repeats` runs after a warm-up call; compile time is separate.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from tdpo_jax import devine, envs, explorer, rollout_kernel
from tdpo_jax.baselines.brax_compat import ensure_device_put_replicated
from tdpo_jax.bench import warp_peer
from tdpo_jax.bench.rows import raw_row
from tdpo_jax.config import for_env, parse_env_options
from tdpo_jax.iteration import (
    init_train_state,
    make_iteration,
    solve_direction,
    steps_per_iteration,
)
from tdpo_jax.line_search import line_search
from tdpo_jax.policy import apply_policy
from tdpo_jax.trust_region import max_step_scale

# MuJoCo's own solver budget and early-exit loop (what `mjx.step` runs unless told otherwise).
DEFAULT_SOLVER = {
    "solver_iterations": 100,
    "solver_ls_iterations": 50,
    "solver_tolerance": 1e-8,
    "solver_loop": "while",
}
# The paper's benchmark budget (C.2: 16 hours on a CPU cluster ≈ 500M samples).
PAPER_BUDGET_ENV_STEPS = 500e6


def timed(fn: Callable[..., Any], *args: Any, repeats: int) -> tuple[float, float]:
    """(compile + first call s, median s of `repeats` further calls) of a jitted `fn`."""
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return first, statistics.median(times)


SOLVER_LABELS = ("default", "mjx", "fused")
ROLLOUTS = ("scan", "kernel", "warp")  # what `BenchSettings.rollouts` may name


def solver_settings(
    env_name: str, which: tuple[str, ...], overrides: dict[str, Any] | None = None
) -> dict[str, dict[str, Any]]:
    """{label: env overrides} for the leg's physics settings, on top of `overrides`:
    'default' = MJX with MuJoCo's own solver budget and loop (those fields win), 'mjx' = MJX with
    the env config's budget, 'fused' = the fused pure-JAX physics. Envs without a choice of
    physics get the single setting 'n/a'."""
    unknown = sorted(set(which) - set(SOLVER_LABELS))
    if unknown:
        raise ValueError(f"unknown solver setting(s) {unknown}; valid: {list(SOLVER_LABELS)}")
    overrides = overrides or {}
    config = getattr(envs.make(env_name, **overrides), "config", None)
    if not hasattr(config, "physics"):
        return {"n/a": overrides}
    default = {**overrides, **DEFAULT_SOLVER, "physics": "mjx"}
    by_label = {"default": default, "mjx": {**overrides, "physics": "mjx"},
                "fused": {**overrides, "physics": "fused"}}  # fmt: skip
    return {label: by_label[label] for label in which}


def raw_env(
    env_name: str, overrides: dict, lanes: int, steps: int, repeats: int, settle_steps: int = 0
) -> dict:
    """Raw greedy-rollout throughput and per-batched-step latency of `env_name` at `lanes`.

    The timed scan starts after `settle_steps` untimed steps from reset (`greedy_rollout`).
    """
    env, params = _env_and_initial_policy(env_name, overrides)
    scan, states = greedy_rollout(env, params, lanes, settle_steps)
    compile_s, run_s = timed(jax.jit(lambda s: scan(s, steps)[1]), states, repeats=repeats)
    return raw_row(env_name, lanes, steps, settle_steps, compile_s, run_s)


def greedy_rollout(env: Any, params: Any, lanes: int, settle_steps: int = 0):
    """(scan, states): `scan(states, length)` → (final states, reward sum per lane), a vmapped
    `lax.scan` of env steps under the greedy policy `params`, and `lanes` states from reset
    (key 1) after `settle_steps` untimed steps (the leg falls for its first ~0.3 s, 1200 steps
    at 4 kHz, and the contact solver only works once it has landed)."""

    def scan(states, length: int):
        def step(state, _):
            state = jax.vmap(env.step)(
                state, jax.vmap(lambda o: apply_policy(params, o))(state.obs)
            )
            return state, state.reward

        states, rewards = jax.lax.scan(step, states, None, length=length)
        return states, jnp.sum(rewards, axis=0)

    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), lanes))
    if settle_steps:
        states, _ = jax.jit(scan, static_argnums=1)(states, settle_steps)
    return scan, states


def raw_kernel(
    env_name: str, overrides: dict, lanes: int, steps: int, repeats: int, settle_steps: int = 0
) -> dict:
    """`raw_env` by the rollout kernel: greedy rollouts of settle + steps steps from reset, all of
    them timed (the kernel always starts at reset), so the latency is the mean over a whole
    rollout, the leg's free fall included (`settle_timed` in the row says so)."""
    env, params = _env_and_initial_policy(env_name, overrides)
    keys = jax.random.split(jax.random.PRNGKey(1), lanes)
    times = jnp.zeros((lanes, 1), jnp.int32)
    greedy = jnp.zeros((lanes, env.action_size))
    total = settle_steps + steps
    fn = jax.jit(lambda k: rollout_kernel.rollouts(
        env, params, k, times, greedy, horizon=total, discount=0.99, window=0
    ).discounted_return)  # fmt: skip
    compile_s, run_s = timed(fn, keys, repeats=repeats)
    row = raw_row(env_name, lanes, total, settle_steps, compile_s, run_s)
    return {**row, "settle_timed": True}


def _env_and_initial_policy(env_name: str, overrides: dict) -> tuple[Any, dict]:
    """The env and TDPO's initial policy for it (seed 0), as both raw benchmarks drive it."""
    env = envs.make(env_name, **overrides)
    config, hparams = for_env(env)
    return env, init_train_state(env, config, jax.random.PRNGKey(0), hparams).params


def tdpo_phases(env_name: str, overrides: dict, settings: dict, repeats: int) -> dict:
    """Times of one TDPO iteration's phases, the whole iteration, and its compile."""
    env = envs.make(env_name, **overrides)
    config, hparams = for_env(env, **settings)
    hparams = jax.tree.map(jnp.asarray, hparams)
    state = init_train_state(env, config, jax.random.PRNGKey(0), hparams)
    key = jax.random.PRNGKey(2)

    # Every phase is traced under the matmul precision that make_iteration runs the whole
    # iteration with, so the phases add up to the iteration (the rollouts' policy matmuls, and
    # MJX's physics, would otherwise run in TF32 on a GPU here and in full float32 there).
    with jax.default_matmul_precision("highest"):
        sample = jax.jit(lambda p, s, k: devine.sample(env, p, s, k, config, hparams))
        t_sample = timed(sample, state.params, state.explorer.log_std, key, repeats=repeats)
        batch = sample(state.params, state.explorer.log_std, key)
        solve = jax.jit(lambda p, b: solve_direction(p, b, config, hparams))
        t_solve = timed(solve, state.params, batch, repeats=repeats)
        _, direction, info = solve(state.params, batch)
        alpha = max_step_scale(info.xAx, hparams)
        search = jax.jit(lambda p, d, a, k: line_search(env, p, d, a, k, config, hparams))
        t_search = timed(search, state.params, direction, alpha, key, repeats=repeats)
        update = jax.jit(
            lambda e, b: explorer.update_explorer(e, b.offset, b.advantage, hparams.explorer_lr)
        )
        t_update = timed(update, state.explorer, batch, repeats=repeats)
    iteration = jax.jit(make_iteration(env, config))
    t_iteration = timed(iteration, state, hparams, repeats=repeats)
    per_iteration = steps_per_iteration(config, env.action_size)
    num, _ = devine.num_samples(config, env.action_size)
    return {
        "env": env_name,
        "num_pairs": num,
        "horizon": config.horizon,
        "line_search_rollouts": config.line_search_num_coefs * config.line_search_states,
        "sampling_lanes": devine.num_rollouts(config, env.action_size),
        "env_steps_per_iteration": per_iteration,
        "sampling_s": t_sample[1],
        "surrogate_cg_s": t_solve[1],
        "line_search_s": t_search[1],
        "explorer_s": t_update[1],
        "iteration_s": t_iteration[1],
        "iteration_compile_s": t_iteration[0],
        "train_env_steps_per_s": per_iteration / t_iteration[1],
    }


def sweep_speedup(env_name: str, overrides: dict, settings: dict, seeds: int, repeats: int) -> dict:
    """env_steps/s of `seeds` seeds vmapped into one iteration against one seed."""
    env = envs.make(env_name, **overrides)
    config, hparams = for_env(env, **settings)
    hparams = jax.tree.map(jnp.asarray, hparams)
    iteration = make_iteration(env, config)
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    states = jax.vmap(lambda k: init_train_state(env, config, k, hparams))(keys)
    batched = jax.jit(jax.vmap(iteration, in_axes=(0, None)))
    compile_s, run_s = timed(batched, states, hparams, repeats=repeats)
    per_iteration = steps_per_iteration(config, env.action_size)
    return {
        "env": env_name,
        "seeds": seeds,
        "iteration_s": run_s,
        "compile_s": compile_s,
        "train_env_steps_per_s": seeds * per_iteration / run_s,
    }


def brax_ppo(env_name: str, overrides: dict, lanes: int, episode_length: int) -> dict:
    """Brax PPO's own training env steps/s on the same env (its last epoch, after compile)."""
    from brax.training.agents.ppo import train as ppo

    ensure_device_put_replicated()  # brax 0.14.2 calls it; jax 0.10 has none
    env = envs.make(env_name, **overrides)
    reports: list[dict] = []
    # 4 epochs of 4 training steps (one unroll of 10 steps per lane each); the first two epochs
    # include compiles (measured: the 2nd one recompiles too), so the last two are reported.
    unroll, minibatches, epochs, steps_per_epoch = 10, 4, 4, 4
    ppo.train(
        environment=env,
        num_timesteps=epochs * steps_per_epoch * lanes * unroll,
        num_evals=epochs + 1,
        run_evals=False,
        num_envs=lanes,
        batch_size=max(lanes // minibatches, 1),
        num_minibatches=minibatches,
        unroll_length=unroll,
        episode_length=episode_length,
        progress_fn=lambda _, m: reports.append(dict(m)),
    )
    sps = [float(m["training/sps"]) for m in reports[-2:]]
    return {"env": env_name, "lanes": lanes, "env_steps_per_s": statistics.median(sps)}


def minutes_for_budget(compile_s: float, env_steps_per_s: float) -> float:
    """Wall minutes for the paper's 500M env steps at a measured rate, one compile included
    (an extrapolation from the timed iterations, not a 500M-step run)."""
    return (compile_s + PAPER_BUDGET_ENV_STEPS / env_steps_per_s) / 60


def peak_memory_bytes() -> int | None:
    """Peak memory of the busiest local device, where the backend reports it (GPU; not CPU)."""
    peaks = [(d.memory_stats() or {}).get("peak_bytes_in_use") for d in jax.local_devices()]
    return max((p for p in peaks if p is not None), default=None)


@dataclasses.dataclass(frozen=True)
class BenchSettings:
    """Measure raw env ceilings, TDPO phase times, seeds vmapped and Brax PPO on one device."""

    envs: tuple[str, ...] = ("leg", "leg_100hz", "pendulum_nlr_v1")
    """Registered env names to measure."""
    lanes: tuple[int, ...] = (256, 1024, 4096)
    """Lane counts of the raw env measurement (the TDPO sampling lane count 2N is added)."""
    raw_steps: int = 200
    """Steps of each raw env scan (latency = scan time / raw_steps)."""
    raw_settle_steps: int = 0
    """Untimed steps from reset before the raw scan (e.g. 1600 lets the 4 kHz leg land first)."""
    solvers: tuple[str, ...] = ("default", "mjx", "fused")
    """Leg physics settings of the raw measurement: 'default' = MJX with MuJoCo's 100 iterations
    / 50 line-search iterations, 'mjx' = MJX with the env config's budget (8/4), 'fused' = the
    fused pure-JAX physics. Ignored for envs without a choice of physics."""
    train_solvers: tuple[str, ...] = ("fused", "mjx")
    """Settings that the tdpo, sweep and ppo sections run (those also in --solvers come first)."""
    num_pairs: int | None = None
    """TDPO pairs N (default: the env's); small values make a quick CPU run."""
    horizon: int | None = None
    """TDPO horizon T (default: the env's)."""
    branches_per_base: int | None = None
    """K DeVine branches per base rollout (default 1, the reference; see TDPOConfig)."""
    seeds: int = 8
    """Seeds vmapped together in the sweep measurement (compared with 1 seed; 1 skips it)."""
    devices: tuple[int, ...] = ()
    """Device counts the sweep section also runs on (e.g. --devices 1 2 4 8; one device is always
    the baseline): a sweep of --seeds seeds per device, and one run with its rollouts split
    (`tdpo_jax.bench.devices`). Empty: none."""
    repeats: int = 3
    """Timed repeats after the warm-up call; the median is reported."""
    ppo_lanes: int = 1024
    """Parallel envs of the Brax PPO measurement."""
    rollouts: tuple[str, ...] | None = None
    """What the sections compare: 'scan' and 'kernel' (TDPOConfig.rollout) in the raw, tdpo and
    sweep sections ('kernel' only where the env has a lane model: the leg's fused physics, the
    pendulums; on a CPU it is interpreted through XLA and its times mean little), and 'warp' in
    the raw section: MuJoCo Warp stepping the leg's MuJoCo model, the physics alone, under the MJX
    solver settings (`tdpo_jax.bench.warp_peer`, the [warp] extra). Default: scan and kernel, and
    warp on a GPU where MuJoCo Warp is installed."""
    sections: tuple[str, ...] = ("raw", "tdpo", "sweep", "ppo")
    """What to measure per env, in this order: raw env ceilings, TDPO phases, seeds vmapped,
    Brax PPO (the ratio to raw needs 'raw' before 'tdpo')."""
    env_option: tuple[str, ...] = ()
    """Config overrides for every env as KEY=VALUE (e.g. --env-option solver_loop=fixed); the
    'default' solver setting still runs MuJoCo's own solver fields."""
    json: Path | None = None
    """Write the full result here as JSON."""
    x64: bool = False
    """Compute in float64."""


def validate_settings(settings: BenchSettings) -> None:
    """Raises one ValueError listing every bad setting (before anything is timed)."""
    problems = []
    unknown = [name for name in settings.envs if name not in envs.registered()]
    if unknown:
        problems.append(f"unknown env(s) {unknown}; valid: {', '.join(envs.registered())}")
    counts = {name: getattr(settings, name) for name in ("raw_steps", "repeats", "seeds")}
    counts = {**counts, "ppo_lanes": settings.ppo_lanes, "lanes": min(settings.lanes, default=0)}
    bad = {name: n for name, n in counts.items() if n < 1}
    if settings.raw_settle_steps < 0:
        bad["raw_settle_steps"] = settings.raw_settle_steps
    if bad:
        problems.append(f"counts must be ≥ 1 (raw_settle_steps ≥ 0), got {bad}")
    for flag, given in (
        ("--solvers", settings.solvers),
        ("--train-solvers", settings.train_solvers),
    ):
        if not given or set(given) - set(SOLVER_LABELS):
            problems.append(f"{flag} takes {', '.join(SOLVER_LABELS)}, got {list(given)}")
    local = jax.local_device_count()
    if any(not 1 <= count <= local for count in settings.devices):
        problems.append(f"--devices {list(settings.devices)}: valid counts are 1 … {local} (local)")
    if settings.rollouts is not None:
        if not settings.rollouts or set(settings.rollouts) - set(ROLLOUTS):
            problems.append(
                f"--rollouts takes {', '.join(ROLLOUTS)}, got {list(settings.rollouts)}"
            )
        elif "warp" in settings.rollouts and not warp_peer.available():
            problems.append(f"--rollouts warp needs MuJoCo Warp: {warp_peer.INSTALL_HINT}")
    sections = [s for s in settings.sections if s not in ("raw", "tdpo", "sweep", "ppo")]
    if sections or not settings.sections:
        problems.append(
            f"--sections takes raw, tdpo, sweep and/or ppo, got {list(settings.sections)}"
        )
    if not unknown:  # every override must be valid for every env, before anything is timed
        try:
            overrides = parse_env_options(settings.env_option)
            tdpo = _tdpo_overrides(settings)
            for name in settings.envs:
                for_env(envs.make(name, **overrides), **tdpo)
        except ValueError as error:
            problems.append(str(error))
    if problems:
        raise ValueError("; ".join(problems))


def _tdpo_overrides(settings: BenchSettings) -> dict[str, Any]:
    """The TDPO settings that `settings` overrides (the others stay the env's)."""
    return {
        k: v
        for k, v in (
            ("num_pairs", settings.num_pairs),
            ("horizon", settings.horizon),
            ("branches_per_base", settings.branches_per_base),
        )
        if v is not None
    }


def run_bench(
    settings: BenchSettings,
    log: Callable[[str], None] = print,
    save: Callable[[dict[str, Any]], None] = lambda _: None,
) -> dict[str, Any]:
    """Measures what `settings` names on the default device; returns a JSON-ready dict.

    `save(result)` is called after every measurement, so a long run that is cut off keeps what
    it measured so far.

    Raises:
      ValueError: a bad setting (`validate_settings`), before anything is measured.
    """
    validate_settings(settings)
    tdpo = _tdpo_overrides(settings)
    env_overrides = parse_env_options(settings.env_option)
    from tdpo_jax.sharding import describe_devices

    result: dict[str, Any] = {
        "device": describe_devices(jax.local_devices()[:1]),
        "local_devices": describe_devices(),
        "jax": jax.__version__,
        "settings": {
            k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(settings).items()
        },
        "rollouts": list(rollouts_of(settings)),  # the default resolved on this machine
        "raw": [],
        "tdpo": [],
        "sweep": [],
        "devices": [],
        "ppo": [],
    }
    for name in settings.envs:
        _measure_env(name, settings, tdpo, env_overrides, result, log, save)
    result["peak_memory_bytes"] = peak_memory_bytes()
    return result


def _measure_env(
    name: str,
    settings: BenchSettings,
    tdpo: dict[str, Any],
    env_overrides: dict[str, Any],
    result: dict[str, Any],
    log: Callable[[str], None],
    save: Callable[[dict[str, Any]], None],
) -> None:
    """Appends `settings.sections` for env `name` to `result`, in the order asked."""
    solvers = solver_settings(name, settings.solvers, env_overrides)
    trained = solver_settings(name, settings.train_solvers, env_overrides)
    # The raw ceiling is measured for every setting, at the asked lane counts and at TDPO's
    # sampling lane count; TDPO, sweeps and PPO for the train settings. Sections run in the order
    # asked (cheap ones first keeps the most of a run cut short by a time limit).
    env = envs.make(name, **next(iter(trained.values())))
    config, _ = for_env(env, **tdpo)
    sampling_lanes = devine.num_rollouts(config, env.action_size)

    def measure_raw() -> None:
        for solver, solver_overrides in solvers.items():
            for rollout, raw in (
                ("scan", raw_env), ("kernel", raw_kernel), ("warp", warp_peer.raw_warp)
            ):  # fmt: skip
                if not _runs(rollout, name, solver_overrides, settings):
                    continue
                for n in sorted({*settings.lanes, sampling_lanes}):
                    row = raw(name, solver_overrides, n, settings.raw_steps, settings.repeats,
                              settings.raw_settle_steps)  # fmt: skip
                    result["raw"].append({**row, "solver": solver, "rollout": rollout})
                    log(
                        f"raw {name} [{solver}, {rollout}] {n} lanes: "
                        f"{row['env_steps_per_s']:.3g} steps/s, "
                        f"{row['step_latency_us']:.1f} µs/step"
                    )
                    save(result)

    def measure_tdpo(label: str, overrides: dict[str, Any]) -> None:
        for rollout in rollouts_of(settings):
            if rollout == "warp" or not _runs(rollout, name, overrides, settings):
                continue
            phases = tdpo_phases(name, overrides, {**tdpo, "rollout": rollout}, settings.repeats)
            log(f"tdpo {name} [{label}, {rollout}]: iteration {phases['iteration_s']:.3g} s")
            ceiling = next(
                (r["env_steps_per_s"] for r in result["raw"]
                 if (r["env"], r["solver"], r["lanes"], r["rollout"])
                 == (name, label, sampling_lanes, rollout)),
                float("nan"),
            )  # fmt: skip
            phases.update(
                solver=label,
                rollout=rollout,
                raw_env_steps_per_s=ceiling,
                ratio_to_raw=phases["train_env_steps_per_s"] / ceiling,
            )
            result["tdpo"].append(phases)
            save(result)

    def measure_sweep(label: str, overrides: dict[str, Any]) -> None:
        if settings.devices:
            measure_devices(label, overrides)
        if settings.seeds == 1:
            return
        # S seeds are one vmapped iteration; one seed is the plain iteration, timed here
        # again when the tdpo section did not run.
        one = next((r for r in result["tdpo"] if (r["env"], r["solver"]) == (name, label)), None)
        one = one or tdpo_phases(name, overrides, tdpo, settings.repeats)
        single = {"env": name, "seeds": 1, "iteration_s": one["iteration_s"],
                  "compile_s": one["iteration_compile_s"],
                  "train_env_steps_per_s": one["train_env_steps_per_s"]}  # fmt: skip
        row = sweep_speedup(name, overrides, tdpo, settings.seeds, settings.repeats)
        row["speedup_over_one_seed"] = (
            row["train_env_steps_per_s"] / single["train_env_steps_per_s"]
        )
        for r in (single, row):
            r["minutes_for_paper_budget"] = minutes_for_budget(
                r["compile_s"], r["train_env_steps_per_s"]
            )
        result["sweep"] += [{**single, "solver": label}, {**row, "solver": label}]
        log(f"sweep {name} [{label}]: {settings.seeds} seeds, iteration {row['iteration_s']:.3g} s")
        save(result)

    def measure_devices(label: str, overrides: dict[str, Any]) -> None:
        from tdpo_jax.bench import devices as scaling

        counts = scaling.device_counts(settings.devices)
        rows = scaling.sweep_over_devices(
            name, overrides, tdpo, settings.seeds, counts, settings.repeats
        ) + scaling.one_run_over_devices(name, overrides, tdpo, counts, settings.repeats)
        result["devices"] += [{**row, "solver": label} for row in rows]
        log(f"devices {name} [{label}]: {counts} device(s)")
        save(result)

    def measure_ppo(label: str, overrides: dict[str, Any]) -> None:
        horizon = settings.horizon or env.tdpo_defaults["horizon"]
        row = brax_ppo(name, overrides, settings.ppo_lanes, horizon)
        result["ppo"].append({**row, "solver": label})
        log(f"ppo {name} [{label}]: {row['env_steps_per_s']:.3g} env steps/s")
        save(result)

    def per_setting(fn: Callable[[str, dict[str, Any]], None]) -> Callable[[], None]:
        return lambda: [fn(label, overrides) for label, overrides in trained.items()]

    measure = {"raw": measure_raw, "tdpo": per_setting(measure_tdpo),
               "sweep": per_setting(measure_sweep), "ppo": per_setting(measure_ppo)}  # fmt: skip
    for section in settings.sections:
        measure[section]()


def rollouts_of(settings: BenchSettings) -> tuple[str, ...]:
    """The rollouts the bench compares (`BenchSettings.rollouts`, its default resolved here)."""
    if settings.rollouts is not None:
        return settings.rollouts
    on_gpu = jax.default_backend() == "gpu"
    return ("scan", "kernel") + (("warp",) if on_gpu and warp_peer.available() else ())


def _runs(rollout: str, name: str, overrides: dict[str, Any], settings: BenchSettings) -> bool:
    """Whether the bench measures `rollout` for env `name` with these env overrides (Warp: only
    where the setting steps the MuJoCo model, not the fused physics's own)."""
    if rollout not in rollouts_of(settings):
        return False
    if rollout == "warp":
        return overrides.get("physics") == "mjx" and warp_peer.supports(name, overrides)
    return rollout == "scan" or rollout_kernel.supports(envs.make(name, **overrides))


def format_tables(result: dict[str, Any]) -> str:
    """The bench result as plain-text tables."""
    lines = [f"device {result['device']} (local: {result['local_devices']}), jax {result['jax']}"]
    lines += ["", "raw env"]
    lines.append(
        f"{'env':<18}{'solver':>8}{'rollout':>8}{'lanes':>8}{'steps/s':>12}{'µs/step':>10}"
    )
    for r in result["raw"]:
        lines.append(
            f"{r['env']:<18}{r['solver']:>8}{r.get('rollout', 'scan'):>8}{r['lanes']:>8}"
            f"{r['env_steps_per_s']:>12.4g}{r['step_latency_us']:>10.1f}"
        )
    if any(r.get("rollout") == "warp" for r in result["raw"]):
        lines.append(
            "(warp: MuJoCo Warp, the physics alone: no policy, motor, delays, noise, reward)"
        )
    lines += [
        "",
        "TDPO iteration: phase times (s), compile (s), training env steps/s, ratio to raw",
    ]
    cols = {"sampling_s": "sampling", "surrogate_cg_s": "grad+CG", "line_search_s": "line srch",
            "explorer_s": "explorer", "iteration_s": "iteration", "iteration_compile_s": "compile",
            "train_env_steps_per_s": "steps/s", "ratio_to_raw": "/raw"}  # fmt: skip
    head = f"{'env':<18}{'solver':>8}{'rollout':>8}"
    lines.append(head + "".join(f"{c:>11}" for c in cols.values()))
    for r in result["tdpo"]:
        label = f"{r['env']:<18}{r['solver']:>8}{r.get('rollout', 'scan'):>8}"
        lines.append(label + "".join(f"{r[c]:>11.4g}" for c in cols))
    if result["sweep"]:
        lines += ["", "seeds vmapped in one iteration"]
        for r in result["sweep"]:
            lines.append(
                f"{r['env']:<18}{r['seeds']:>4} seeds {r['train_env_steps_per_s']:>12.4g} "
                f"steps/s, iteration {r['iteration_s']:.4g} s, 500M env steps in "
                f"{r['minutes_for_paper_budget']:.3g} min (extrapolated, compile included)"
            )
    if result["devices"]:
        from tdpo_jax.bench.devices import format_rows

        lines += ["", *format_rows(result["devices"])]
    for r in result["ppo"]:
        lines.append(
            f"Brax PPO {r['env']} [{r['solver']}] {r['lanes']} lanes: "
            f"{r['env_steps_per_s']:.4g} env steps/s"
        )
    if result["peak_memory_bytes"] is not None:
        lines.append(f"peak device memory {result['peak_memory_bytes'] / 2**30:.2f} GiB")
    return "\n".join(lines)
