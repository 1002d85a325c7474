"""`python -m tdpo_jax.train`: train TDPO on a registered env and write a run directory.

Every TDPO setting is a flag generated from `TDPOConfig` and `HParams` (their docstrings become the
help), so the CLI cannot drift from the library. Unset flags take the env's `tdpo_defaults`, then
the reference's values; `--help` after `--env NAME` shows that env's values as the defaults.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import sys
import typing
from pathlib import Path
from typing import Annotated, Any

import tyro

from tdpo_jax.cli import enable_x64, parse_env_options, run_or_exit


@dataclasses.dataclass(frozen=True)
class RunArgs:
    """Train TDPO on a registered environment; writes metrics, plots and the policy to a run dir."""

    env: str
    """Registered environment name (the list: `python -m tdpo_jax.envs`)."""
    iterations: int = 100
    """TDPO iterations to run."""
    chunk: int = 10
    """Iterations per jitted chunk; progress is printed and metrics written between chunks."""
    seed: int = 0
    """PRNG seed of the policy initialisation and of all sampling."""
    run_dir: Path | None = None
    """Output directory (default: runs/<env>-seed<seed>-<timestamp>)."""
    x64: bool = False
    """Compute in float64, as the reference does (slower on GPUs)."""
    env_option: tuple[str, ...] = ()
    """Environment config overrides as KEY=VALUE (e.g. --env-option dt=0.01)."""
    checkpoint: bool = True
    """Save the final TrainState with orbax under <run_dir>/checkpoint."""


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
    return "{True,False}" if hint is bool else hint.__name__.upper()


def train_args_class(env_defaults: dict[str, Any] | None = None, env_name: str | None = None):
    """The flag dataclass: `RunArgs` plus one optional flag per TDPO setting."""
    cls = dataclasses.make_dataclass(
        "TrainArgs", tdpo_flag_fields(env_defaults, env_name), bases=(RunArgs,), frozen=True
    )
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
    """Entry point of `python -m tdpo_jax.train`; exits 2 with one line on bad input."""
    argv = sys.argv[1:] if argv is None else list(argv)
    env_name, env_defaults = (
        peek_env_defaults(argv) if "--help" in argv or "-h" in argv else (None, None)
    )
    args = tyro.cli(
        train_args_class(env_defaults, env_name),
        args=argv,
        prog="python -m tdpo_jax.train",
        description=RunArgs.__doc__,
    )
    enable_x64(args.x64)
    run_or_exit(lambda: _run(args))


def _run(args: Any) -> None:
    import jax

    from tdpo_jax import envs
    from tdpo_jax.config import for_env
    from tdpo_jax.run import run_training

    if args.iterations < 1 or args.chunk < 1:
        raise ValueError(f"--iterations {args.iterations} and --chunk {args.chunk} must be ≥ 1")
    env = envs.make(args.env, **parse_env_options(args.env_option))
    run_fields = {f.name for f in dataclasses.fields(RunArgs)}
    overrides = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(args)
        if f.name not in run_fields and getattr(args, f.name) is not None
    }
    config, hparams = for_env(env, **overrides)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = args.run_dir or Path("runs") / f"{args.env}-seed{args.seed}-{stamp}"
    print(
        f"tdpo_jax: env {args.env} on {jax.devices()[0].platform} "
        f"({jax.devices()[0].device_kind}), run dir {run_dir}"
    )
    print("config: " + json.dumps(dataclasses.asdict(config)))
    print("hparams: " + json.dumps(hparams._asdict()))
    run_training(
        env,
        config,
        hparams,
        seed=args.seed,
        num_iterations=args.iterations,
        chunk_size=args.chunk,
        run_dir=run_dir,
        env_name=args.env,
        env_options=parse_env_options(args.env_option),
        save_checkpoint=args.checkpoint,
    )
