"""`python -m tdpo_jax.train`: train TDPO on a registered env and write a run directory.

Every TDPO setting is a flag generated from `TDPOConfig` and `HParams` (their docstrings become the
help), so the CLI cannot drift from the library. Unset flags take the env's `tdpo_defaults`, then
the reference's values; `--help` after `--env NAME` shows that env's values as the defaults.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
import types
import typing
from pathlib import Path
from typing import Annotated, Any

import tyro

from tdpo_jax.cli import (
    NON_FINITE,
    enable_x64,
    exit_with_error,
    given_flags,
    parse_args,
    parse_env_options,
    run_or_exit,
    use_compile_cache,
)


def _flag(help: str, hint: str | None = None, metavar: str | None = None) -> Any:
    """A flag's help (one paragraph), default hint and metavar (tyro's own shows `{None}|INT`)."""
    return tyro.conf.arg(help=" ".join(help.split()), help_behavior_hint=hint, metavar=metavar)


@dataclasses.dataclass(frozen=True)
class RunArgs:
    """Train TDPO on a registered environment; writes metrics, checkpoints, logs and the policy to
    a run directory. `--resume RUN_DIR` continues an interrupted run."""

    env: Annotated[
        str | None,
        _flag("Registered environment name (the list: `python -m tdpo_jax.envs`).",
              "(required unless --resume)", "NAME"),
    ] = None  # fmt: skip
    iterations: Annotated[
        int | None,
        _flag("TDPO iterations in total.", "(default: 100; with --resume: the run's own)", "INT"),
    ] = None
    num_timesteps: Annotated[
        int | None,
        _flag("Budget in env steps instead of --iterations, rounded up to whole iterations "
              "(every iteration simulates the same number of steps).", "(default: none)", "INT"),
    ] = None  # fmt: skip
    seed: Annotated[
        int | None,
        _flag("PRNG seed of the policy initialisation and of all sampling.",
              "(default: 0; with --resume: the run's own)", "INT"),
    ] = None  # fmt: skip
    run_dir: Annotated[
        Path | None,
        _flag("Output directory; must not exist or be empty, unless --overwrite.",
              "(default: a new runs/<env>-seed<seed>-<date>-<time>-<random>)", "DIR"),
    ] = None  # fmt: skip
    config: Annotated[
        Path | None,
        _flag("Start from the settings in this JSON file (a run directory's config.json, or "
              "`python -m tdpo_jax.hpo`'s best_config.json: env, env_options, seed, config, "
              "hparams, x64); flags given as well override it.", "(default: none)", "FILE"),
    ] = None  # fmt: skip
    overwrite: bool = False
    """Replace the run in an existing --run-dir (only a run's own files are removed)."""
    resume: Annotated[
        Path | None,
        _flag("Continue the run in this directory from its latest checkpoint, with its saved "
              "settings; ends bit-identical to an uninterrupted run.", "(default: a new run)",
              "RUN_DIR"),
    ] = None  # fmt: skip
    allow_config_change: bool = False
    """With --resume: accept settings that differ from the run's saved ones."""
    x64: bool = False
    """Compute in float64, as the reference does (slower on GPUs); --resume keeps the run's."""
    env_option: tuple[str, ...] = ()
    """Environment config overrides as KEY=VALUE (e.g. --env-option dt=0.01 max_torque=1.5; a
    repeated --env-option adds to the earlier ones)."""
    compile_cache: Annotated[
        str,
        _flag("Keep compiled programs in JAX's persistent compilation cache, so a rerun or a "
              "--resume of the same settings on the same kind of device skips the compile: "
              "'auto' uses the cache JAX is given (JAX_COMPILATION_CACHE_DIR) or else "
              "~/.cache/tdpo_jax/jax ($XDG_CACHE_HOME), 'off' none, or a folder.",
              "(default: auto)", "{auto,off,DIR}"),
    ] = "auto"  # fmt: skip


def run_flag_fields() -> list[tuple]:
    """(flag, type with help, default) for every `RunOptions` field: the run flags, generated
    from the options object as the TDPO flags are from TDPOConfig and HParams. A flag's default
    is the option's; whether it was given at all is read from argv (`given_flags`), so that
    `--resume` keeps the run's own options unless a flag changes one."""
    from tdpo_jax.train.options import run_flags

    fields = []
    for flag, _, hint, help_text, default_hint in run_flags():
        default = _option_defaults()[flag]
        shown = None if hint is bool else metavar(hint)
        if flag == "log":  # a comma-separated string on the command line
            hint, default, shown = str, ",".join(default), "TARGETS"
            help_text += " Available: " + ", ".join(_sink_names()) + "."
        argument = _flag(help_text, default_hint, shown)
        fields.append((flag, Annotated[hint, argument], dataclasses.field(default=default)))
    return fields


def _sink_names() -> list[str]:
    from tdpo_jax.train.sinks import registered

    return list(registered())


def tdpo_flag_fields(env_defaults: dict[str, Any] | None, env_name: str | None) -> list[tuple]:
    """(name, Optional[type] with help, default None) for every TDPOConfig and HParams field.

    The default stays None (so an explicit flag can be told from an unset one); the help shows
    `env_defaults` (the env's resolved settings) when known, else the reference's value.
    """
    from tdpo_jax.config import HParams, TDPOConfig, field_docs

    fields = []
    for cls in (TDPOConfig, HParams):
        hints, docs = typing.get_type_hints(cls), field_docs(cls)
        reference = (
            {f.name: f.default for f in dataclasses.fields(cls)}
            if dataclasses.is_dataclass(cls)
            else cls._field_defaults
        )
        for name, hint in hints.items():
            if env_defaults is None:
                hint_text = (
                    f"(default: the env's value, else {reference[name]!r}; "
                    "`--env NAME --help` shows the env's)"
                )
            else:
                hint_text = f"(default: {env_defaults[name]!r} for {env_name}"
                hint_text += (
                    ")" if env_defaults[name] == reference[name] else
                    f"; reference {reference[name]!r})"
                )  # fmt: skip
            argument = tyro.conf.arg(
                help=docs.get(name, ""), help_behavior_hint=hint_text, metavar=metavar(hint)
            )
            fields.append((name, Annotated[hint | None, argument], dataclasses.field(default=None)))
    return fields


def metavar(hint: Any) -> str:
    """How a TDPO flag's value is written in --help (tyro's own would show `{None}|INT`)."""
    if typing.get_origin(hint) is typing.Literal:
        return "{" + ",".join(map(str, typing.get_args(hint))) + "}"
    if typing.get_origin(hint) is tuple:
        item = metavar(typing.get_args(hint)[0])
        return f"{item} [{item} ...]"
    if typing.get_origin(hint) in (typing.Union, types.UnionType):  # e.g. float | None
        return metavar(next(a for a in typing.get_args(hint) if a is not type(None)))
    return "{True,False}" if hint is bool else hint.__name__.upper()


def train_args_class(env_defaults: dict[str, Any] | None = None, env_name: str | None = None):
    """The flag dataclass: `RunArgs`, one flag per run option and one optional flag per TDPO
    setting."""
    fields = [*run_flag_fields(), *tdpo_flag_fields(env_defaults, env_name)]
    cls = dataclasses.make_dataclass("TrainArgs", fields, bases=(RunArgs,), frozen=True)
    cls.__doc__ = RunArgs.__doc__
    return cls


def peek_env_defaults(argv: list[str]) -> tuple[str | None, dict[str, Any] | None]:
    """(env name, its resolved TDPO settings) if argv names a valid env, else (name, None)."""
    name, options = None, []
    for i, arg in enumerate(argv):
        value = argv[i + 1] if i + 1 < len(argv) else None
        if arg.startswith("--env="):
            name = arg.partition("=")[2]
        elif arg == "--env":
            name = value
        elif arg in ("--env-option", "--env_option"):  # a tuple flag: values up to the next flag
            following = argv[i + 1 :]
            flags = [j for j, v in enumerate(following) if v.startswith("-")]
            options += following[: flags[0] if flags else None]
    if name is None:
        return None, None
    try:
        from tdpo_jax import envs
        from tdpo_jax.config import for_env

        config, hparams = for_env(envs.make(name, **parse_env_options(options)))
    except ValueError:
        return name, None  # the real run reports it
    return name, {**dataclasses.asdict(config), **hparams._asdict()}


def main(argv: list[str] | None = None) -> None:
    """Entry point of `python -m tdpo_jax.train`; exits 2 with one line on bad input, 3 when
    training stops on non-finite values, 4 when the run's files cannot be written, 130 / 143
    after SIGINT / SIGTERM (state saved)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    env_name, env_defaults = (
        peek_env_defaults(argv) if "--help" in argv or "-h" in argv else (None, None)
    )
    cls = train_args_class(env_defaults, env_name)
    args = parse_args(cls, argv, "python -m tdpo_jax.train", " ".join(RunArgs.__doc__.split()))
    given = given_flags(cls, argv)
    import jax

    from tdpo_jax.train import NonFiniteError

    try:
        run_or_exit(lambda: _run(args, given))
    except NonFiniteError as error:
        exit_with_error(str(error), status=NON_FINITE)
    except (jax.errors.JaxRuntimeError, MemoryError) as error:  # settings the device can't hold
        first = (str(error).strip().splitlines() or [type(error).__name__])[0][:300]
        exit_with_error(
            f"the device failed: {first} (if it ran out of memory: lower num_pairs, horizon or "
            "line_search_states)"
        )


@functools.cache
def _option_defaults() -> dict[str, Any]:
    """Run flag → the default of its RunOptions field."""
    from tdpo_jax.train.options import DEFAULTS, run_flags

    return {flag: getattr(DEFAULTS, name) for flag, name, *_ in run_flags()}


def _run(args: Any, given: set[str]) -> None:
    from tdpo_jax.train.options import RunOptions, run_flags
    from tdpo_jax.train.sinks import parse_log_targets

    options = {name: getattr(args, flag) for flag, name, *_ in run_flags() if flag in given}
    if "log" in options:
        options["log"] = parse_log_targets(options["log"])
    checked = RunOptions(**options)  # bad options: one line, before anything is read or made
    cache = use_compile_cache(args.compile_cache)
    if cache is not None:
        print(f"compile cache: {cache}")
    if args.resume is not None:
        _resume(args, options)  # the changes, applied to the run's own options
    else:
        _new_run(args, checked)


def _tdpo_overrides(args: Any) -> dict[str, Any]:
    run_fields = {f.name for f in dataclasses.fields(RunArgs)} | set(_option_defaults())
    return {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(args)
        if f.name not in run_fields and getattr(args, f.name) is not None
    }


def _new_run(args: Any, options: Any) -> None:
    from tdpo_jax import envs, rollout_kernel
    from tdpo_jax.config import for_env
    from tdpo_jax.sharding import describe_devices, lane_mesh
    from tdpo_jax.train.run import run_training

    base = {}
    if args.config is not None:
        from tdpo_jax.rundir.directory import read_settings_file

        base = read_settings_file(args.config)
    env_name = args.env or base.get("env")
    if env_name is None:
        raise ValueError("--env NAME is required (or --resume RUN_DIR, or --config FILE)")
    if args.allow_config_change:
        raise ValueError("--allow-config-change goes with --resume RUN_DIR")
    enable_x64(args.x64 or bool(base.get("x64")))
    env_options = {**base.get("env_options", {}), **parse_env_options(args.env_option)}
    env = envs.make(env_name, **env_options)
    settings = {**base.get("config", {}), **base.get("hparams", {}), **_tdpo_overrides(args)}
    config, hparams = for_env(env, **settings)
    seed = args.seed if args.seed is not None else base.get("seed", 0)
    iterations = args.iterations
    if iterations is None and args.num_timesteps is None:
        iterations = 100
    devices = describe_devices(lane_mesh(config.lane_devices).devices.flat)
    rollouts = "kernel" if rollout_kernel.uses_kernel(config, env) else "scan"
    print(f"tdpo_jax: env {env_name} on {devices}, {rollouts} rollouts")
    print("config: " + json.dumps(dataclasses.asdict(config)))
    print("hparams: " + json.dumps(hparams._asdict()))
    run_training(
        env,
        config,
        hparams,
        seed=seed,
        env_name=env_name,
        num_iterations=iterations,
        num_timesteps=args.num_timesteps,
        run_dir=args.run_dir,
        env_options=env_options,
        options=options,
        overwrite=args.overwrite,
    )


def _resume(args: Any, options: dict[str, Any]) -> None:
    from tdpo_jax.rundir.directory import read_run_config
    from tdpo_jax.train.run import resume_training

    if args.run_dir is not None or args.overwrite or args.config is not None:
        raise ValueError(
            "--resume RUN_DIR continues that directory with its settings: drop "
            "--run-dir/--overwrite/--config"
        )
    record = read_run_config(args.resume)
    enable_x64(args.x64 or bool(record.get("x64")))
    changes = _tdpo_overrides(args)
    if args.env is not None:
        changes["env"] = args.env
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.env_option:
        changes["env_options"] = {
            **record.get("env_options", {}),
            **parse_env_options(args.env_option),
        }
    resume_training(
        args.resume,
        num_iterations=args.iterations,
        num_timesteps=args.num_timesteps,
        options=options,
        changes=changes,
        allow_config_change=args.allow_config_change,
    )
