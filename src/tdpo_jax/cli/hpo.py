"""`python -m tdpo_jax.hpo`: search TDPO settings with Optuna; the search is `tdpo_jax.hpo`.

Many such commands (on many machines) may share one study through --storage; with the flags of
`cli.processes` several processes form one worker whose batches span all their devices
(process 0 talks to the study and writes --out-dir).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Literal

import tyro

from tdpo_jax.cli import enable_x64, parse_args, parse_env_options, run_or_exit
from tdpo_jax.cli.processes import GroupFlags, ProcessArgs, join, run_in_group, shared_settings


@dataclasses.dataclass(frozen=True)
class HpoArgs:
    """Search TDPO settings with Optuna (TPE); each batch of proposals × seeds is one program."""

    env: str
    """Registered environment name."""
    trials: int = 30
    """Finished trials the study should hold (a resumed study counts the ones it has)."""
    batch: int = 10
    """Proposals per batch; batch × seeds lanes train as one compiled vmapped program (the
    paper's Optuna runs: 10 proposals × 3 seeds a round, C.10.3)."""
    iterations: int = 100
    """TDPO iterations per trial (the budget every proposal gets)."""
    seeds: int = 3
    """Seeds per proposal, 0 … seeds−1, the same for every trial; the value is their mean."""
    space: tuple[str, ...] = ()
    """Searched settings as NAME=LOW:HIGH or NAME=V1,V2,... (a batch's proposals are grouped by
    their TDPOConfig values, one program per group; each value and group size compiles once).
    Default: discount, wasserstein_coef, trust_region_radius,
    cg_damping, init_exploration_std and explorer_lr over a factor 10 either side of the env's."""
    set: tuple[str, ...] = ()
    """Fixed TDPO settings for every trial as NAME=VALUE (e.g. --set num_pairs=64; a repeated --set
    adds to the earlier ones)."""
    objective: Literal["final", "best_last_k"] = "final"
    """'final': the score of the last policy; 'best_last_k': the best score of the last k."""
    last_k: int = 10
    """k of --objective best_last_k."""
    eval_episodes: int = 16
    """Fixed initial states each score averages over."""
    eval_seed: int = 0
    """Seed of those states (as `python -m tdpo_jax.evaluate --seed`)."""
    eval_discount: float | None = None
    """γ of the score (default: the env's payoff metric, as evaluate and compare score:
    `tdpo_jax.scoring.env_metric`, whatever γ a trial trains at)."""
    storage: Annotated[str | None, tyro.conf.arg(aliases=("--study",))] = None
    """Optuna storage: an RDB URL (sqlite:///hpo.db, postgresql://user@host/db) or a journal
    file (journal:PATH, or a PATH ending in .log / .journal; for a shared file system such as
    NFS). Resumable, and shared: several commands on one storage work on one study. Default:
    in memory."""
    study_name: str | None = None
    """Study name in the storage (default: tdpo-<env>)."""
    out_dir: Path | None = None
    """Where trials.json, best_config.json, best_trial.json, hpo_progress.png go
    (default: runs/hpo-<study name>)."""
    sampler_seed: int = 0
    """Seed of the TPE sampler."""
    enqueue_defaults: bool = True
    """Make the env's default settings the study's first trial (the paper's central guess)."""
    env_option: tuple[str, ...] = ()
    """Environment config overrides as KEY=VALUE."""
    x64: bool = False
    """Compute in float64."""
    devices: int | None = None
    """Local devices (of every process) each batch's lanes are split over (default: all)."""
    stale_after: float = 120.0
    """Seconds without a heartbeat after which a running trial of the study counts as cut off
    (its worker died) and is asked again; workers beat every quarter of this."""
    processes: GroupFlags = ProcessArgs()


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.hpo`; exits 2 with one line on bad input, 130 / 143
    after SIGINT / SIGTERM (the study keeps its finished trials, the outputs their last batch)."""
    args = parse_args(HpoArgs, argv, "python -m tdpo_jax.hpo", HpoArgs.__doc__)
    enable_x64(args.x64)
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # one line per batch is ours
    settings = run_or_exit(lambda: _settings(args))  # what needs no JAX: before joining a group
    join(args.processes)
    run_in_group(lambda: _run(args, settings))


def _study_name(args: HpoArgs) -> str:
    return args.study_name or f"tdpo-{args.env}"


def _settings(args: HpoArgs):
    from tdpo_jax.fields import check_seed
    from tdpo_jax.hpo import SearchSettings
    from tdpo_jax.hpo.storage import is_journal

    check_seed(args.eval_seed, "eval_seed")
    check_seed(args.sampler_seed, "sampler_seed")
    if args.storage is not None and "://" not in args.storage and not is_journal(args.storage):
        raise ValueError(
            f"--storage {args.storage!r} is not a database URL; for SQLite: "
            f"sqlite:///{args.storage}, or a journal file: journal:{args.storage}"
        )
    if not args.stale_after > 0:
        raise ValueError(f"--stale-after {args.stale_after} must be > 0 (seconds)")
    env_options = parse_env_options(args.env_option)
    settings = SearchSettings(
        env=args.env,
        env_options=env_options,
        iterations=args.iterations,
        seeds=args.seeds,
        objective=args.objective,
        last_k=args.last_k if args.objective == "best_last_k" else 1,
        eval_episodes=args.eval_episodes,
        eval_seed=args.eval_seed,
        eval_discount=args.eval_discount,
        fixed=parse_env_options(args.set),
        space=args.space,
        x64=args.x64,
        trials=args.trials,
        batch=args.batch,
        sampler_seed=args.sampler_seed,
        enqueue_defaults=args.enqueue_defaults,
        out_dir=args.out_dir or Path("runs") / f"hpo-{_study_name(args)}",
        devices=args.devices,
    )
    settings.check()
    return settings


def _run(args: HpoArgs, settings) -> None:
    import jax

    from tdpo_jax import envs, processes
    from tdpo_jax.config import check_horizon, for_env
    from tdpo_jax.hpo import InFlight, run_search
    from tdpo_jax.hpo.storage import open_storage
    from tdpo_jax.rundir.directory import check_output_dir
    from tdpo_jax.rundir.signals import run_stoppable
    from tdpo_jax.sharding import describe_devices, lane_mesh

    # Only process 0 talks to the study and writes the outputs: their places may differ.
    processes.check_same(shared_settings(args, leave_out=("storage", "out_dir")), "flags")
    devices = describe_devices(lane_mesh(args.devices).devices.flat)  # a bad count: refused here
    env = envs.make(args.env, **settings.env_options)
    config, _ = for_env(env, **settings.fixed)
    check_horizon(env, config.horizon, args.env)
    if jax.process_index() != 0:
        print(f"tdpo_jax.hpo: process {jax.process_index()} of {jax.process_count()} trains its "
              f"share of process 0's batches")  # fmt: skip

        def on_worker_stop(reason: str) -> None:
            print(f"stopped by {reason}: process {jax.process_index()} trains no more batches; "
                  "the study is process 0's", flush=True)  # fmt: skip

        done = run_stoppable(
            lambda: run_search(
                env, settings, None, _study_name(args), stale_after_s=args.stale_after
            ),
            on_worker_stop,
        )
        print(f"process {done['process']}: trained {done['batches']} batch(es); search over")
        return
    storage = open_storage(args.storage)  # one that cannot be opened: refused here
    check_output_dir(settings.out_dir, "--out-dir")  # before any trial trains
    print(
        f"tdpo_jax.hpo: {args.env} on {devices}; {args.batch} proposals × {args.seeds} seeds "
        f"per batch, {args.iterations} iterations each"
    )

    study_name = _study_name(args)
    in_flight = InFlight()

    def on_stop(reason: str) -> None:
        where = f"study {study_name!r} in {args.storage}" if args.storage else "the study"
        try:  # the batch that trains: asked again by the next run at once
            cut = in_flight.requeue() if args.storage else []
        except Exception:  # noqa: BLE001 - the storage failed: they go stale, as a kill's do
            cut = []
        again = (
            "run the same command again to continue it (the trials cut short"
            + (f", {', '.join(map(str, cut))}," if cut else "")
            + " are asked again)"
            if args.storage
            else "it was in memory (no --storage), so it cannot be continued"
        )
        print(
            f"stopped by {reason}: {where} keeps its finished trials and {settings.out_dir} "
            f"holds the outputs as of the last finished batch; {again}",
            flush=True,
        )

    def search():
        return run_search(
            env, settings, storage, study_name, stale_after_s=args.stale_after,
            in_flight=in_flight,
        )  # fmt: skip

    run_stoppable(search, on_stop)
