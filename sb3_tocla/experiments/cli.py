"""
``sb3-tocla-experiments``: the paper's experiments, one command each (``python -m sb3_tocla.experiments`` too)::

    sb3-tocla-experiments optimise --preset quick --output runs/quick --workers 2
    sb3-tocla-experiments learn    --preset quick --output runs/quick --values optimised
    sb3-tocla-experiments report   --output runs/quick

``optimise`` runs GEGA over each algorithm's paper search space, ``learn`` the learning runs with
Table III's values (or the values ``optimise`` selected), ``report`` makes Tables III-V (Markdown)
and Fig. 3-9 (PNG) from what the other two wrote. Every command can be run again: what has
finished is kept and skipped, what was cut short goes on. Ctrl-C stops a command at once (exit
status 130) and keeps what finished. Before any run, ``optimise`` and ``learn`` make one model of
each algorithm and learn one step, so that arguments that make no model that runs stop them with
the model's own error. docs/reproduction.md has the details.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

from sb3_tocla.experiments.layout import ExperimentMismatchError, check_experiment, write_json_atomic
from sb3_tocla.experiments.presets import PRESETS, VARIANTS, Preset, get_preset, variant_kwargs
from sb3_tocla.experiments.summary import AVERAGES
from sb3_tocla.registry import ALGORITHMS
from sb3_tocla.tuning.commands import (
    dask_executor,
    directory,
    finite_float,
    interrupted,
    json_object,
    non_negative_int,
    positive_int,
    stop_signals,
)

__all__ = ["build_parser", "main"]

_CTRL_C = (
    "Ctrl-C stops {what} at once (exit status 130; SIGTERM too, 143), keeping what finished; the same command goes "
    "on from there."
)


def _algo(text: str) -> str:
    name = text.upper()
    if name not in ALGORITHMS:
        raise argparse.ArgumentTypeError(f"unknown algorithm {text!r}: choose from {', '.join(ALGORITHMS)}")
    return name


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`main`."""
    parser = argparse.ArgumentParser(
        prog="sb3-tocla-experiments",
        description="The TOCLA paper's experiments: optimise (GEGA), learn (learning runs), report (tables and figures).",
        epilog=_CTRL_C.format(what="a command"),
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="{optimise,learn,report}")

    def common(sub: argparse.ArgumentParser, running: bool) -> None:
        sub.add_argument("--output", required=True, type=directory, help="the experiment's folder")
        if not running:
            return
        presets = ", ".join(f"{p.name}: {p.description}" for p in PRESETS.values())
        sub.add_argument("--preset", default="quick", choices=list(PRESETS), help=f"the scale ({presets})")
        sub.add_argument("--algos", nargs="+", type=_algo, default=list(ALGORITHMS), help="the algorithms (default: all four)")
        sub.add_argument(
            "--variant",
            default="package",
            choices=list(VARIANTS),
            help="package: the package's defaults; authors: the paper's authors' code (time limits as terminal, "
            "episode-end replay actor for CACLA and TOCLA, replay critic for CACLA)",
        )
        sub.add_argument("--kwargs", type=json_object, default={}, help="more constructor arguments of every model, as JSON")
        sub.add_argument("--seed", type=non_negative_int, default=0, help="the seed of run 0 (run i uses seed + i)")
        sub.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes (1: this process)")
        sub.add_argument(
            "--dask-scheduler", default=None, metavar="ADDRESS", help="run on this Dask cluster instead of --workers"
        )
        sub.add_argument("--verbose", type=int, choices=[0, 1], default=1, help="0 silent, 1 progress bars and summaries")

    optimise = commands.add_parser(
        "optimise",
        help="GEGA over each algorithm's paper search space (Tables III, IV; Fig. 3-7)",
        epilog=_CTRL_C.format(what="every study"),
    )
    common(optimise, running=True)
    optimise.add_argument("--no-prune", action="store_true", help="run every learning run to its end (same result, slower)")

    learn = commands.add_parser(
        "learn",
        help="the learning runs of the performance experiment (Table V; Fig. 8, 9)",
        epilog=_CTRL_C.format(what="every learning run"),
    )
    common(learn, running=True)
    learn.add_argument(
        "--values",
        default="paper",
        choices=["paper", "optimised"],
        help="paper: Table III's means; optimised: the mean of the best genomes of this folder's optimisation runs",
    )
    learn.add_argument(
        "--average",
        default="arithmetic",
        choices=list(AVERAGES),
        help="with --values optimised: average the learning rates arithmetically (the paper) or in log space",
    )

    report = commands.add_parser("report", help="Tables III-V (Markdown) and Fig. 3-9 (PNG) from the folder's data")
    common(report, running=False)
    report.add_argument(
        "--solved-return",
        type=finite_float,
        default=80.0,
        help="Fig. 9: a run solved if its last 10 episodes average above this",
    )
    return parser


def _identity(args: argparse.Namespace) -> dict[str, Any]:
    # what the data depends on: the preset's numbers (not its description), the variant, the arguments and the seed
    preset = {k: v for k, v in get_preset(args.preset).to_dict().items() if k != "description"}
    return dict(preset=preset, variant=args.variant, kwargs=args.kwargs, seed=args.seed)


def _executor(args: argparse.Namespace, parser: argparse.ArgumentParser) -> tuple[Executor | None, Any]:
    return dask_executor(args.dask_scheduler, parser)


def _model_kwargs(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    return {algo: {**variant_kwargs(args.variant, algo), **args.kwargs} for algo in args.algos}


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run one subcommand.

    :param argv: the arguments (None: ``sys.argv[1:]``)
    :return: the exit status: 0; 1 when some runs failed or data is missing; 130 on Ctrl-C, 143 on SIGTERM
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with stop_signals():
            return _command(parser, args)
    except KeyboardInterrupt as error:  # Ctrl-C, or SIGTERM (Terminated)
        how = f"what finished is kept in {args.output}; run the same command again to go on"
        return interrupted(parser.prog, how, error)


def _command(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    output: Path = args.output
    if args.command == "report":
        from sb3_tocla.experiments.report import make_report

        if not (output / "experiment.json").exists():
            parser.error(f"{output} holds no experiment (no experiment.json): run optimise or learn into it first")
        report = make_report(output, solved_return=args.solved_return)
        for line in report["missing"]:
            print(f"missing: {line}", file=sys.stderr)
        print(f"report: {len(report['files'])} files in {output / 'report'} ({len(report['missing'])} items missing)")
        return 1 if report["missing"] else 0

    twice = sorted({a for a in args.algos if args.algos.count(a) > 1})
    if twice:
        parser.error(f"argument --algos: each algorithm once, got {', '.join(twice)} more than once")
    preset = get_preset(args.preset)
    # every refusal comes before anything is written to the folder
    try:
        check_experiment(output, _identity(args), create=False)
    except ExperimentMismatchError as error:
        parser.error(str(error))
    if args.command == "optimise":
        from sb3_tocla.experiments.optimise import check_model

        kwargs, settings = _model_kwargs(args), None
        _check_models(parser, args, lambda algo: check_model(algo, preset, kwargs[algo]))
    else:
        from sb3_tocla.experiments.learn import check_learning_run

        kwargs, settings = _learn_settings(args, parser, preset)
        _check_models(
            parser, args, lambda algo: check_learning_run(algo, kwargs[algo], args.seed, preset.env_id, preset.env_kwargs)
        )
    executor, client = _executor(args, parser)
    check_experiment(output, _identity(args), create=True)
    if settings is not None:
        write_json_atomic(output / "learn" / "settings.json", settings)
    try:
        return (_optimise if args.command == "optimise" else _learn)(args, preset, kwargs, executor)
    finally:
        if client is not None:
            client.close()


def _check_models(parser: argparse.ArgumentParser, args: argparse.Namespace, check: Callable[[str], None]) -> None:
    # one model of each algorithm, one step: a mistake in the arguments fails here with the model's
    # error, not in every run
    for algo in args.algos:
        try:
            check(algo)
        except Exception as error:  # any error of the env or the model is one of the arguments that made them
            parser.error(
                f"--kwargs and --variant {args.variant} make no {algo} model that runs: {type(error).__name__}: {error}"
            )


def _optimise(args: argparse.Namespace, preset: Preset, kwargs: dict[str, dict[str, Any]], executor: Executor | None) -> int:
    from sb3_tocla.experiments.optimise import run_optimisation

    summary = run_optimisation(
        args.output,
        args.algos,
        preset,
        kwargs,
        seed=args.seed,
        workers=args.workers,
        executor=executor,
        prune=not args.no_prune,
        verbose=args.verbose,
    )
    best = ", ".join(f"{a} {m:.0f} ± {s:.0f}" for a, (m, s) in summary["best"].items())
    print(
        f"optimise: {summary['done']} runs finished now, {summary['skipped']} already done, "
        f"in {summary['seconds'] / 60:.1f} min; best fitness (mean ± std over runs): {best}"
    )
    for run in summary["failed"]:
        print(f"failed: {run}: every evaluation failed (see its result.json)", file=sys.stderr)
    return 1 if summary["failed"] else 0


def _learn_settings(
    args: argparse.Namespace, parser: argparse.ArgumentParser, preset: Preset
) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    # the constructor arguments of each algorithm's learning runs, and learn/settings.json with them
    from sb3_tocla.experiments.learn import hyperparameters

    try:
        values = {a: hyperparameters(args.output, a, args.values, args.average, preset.optimisation_runs) for a in args.algos}
    except FileNotFoundError as error:
        parser.error(str(error))
    kwargs = {a: {**values[a], **k} for a, k in _model_kwargs(args).items()}
    settings_path = args.output / "learn" / "settings.json"
    settings = json.loads(settings_path.read_text()) if settings_path.exists() else {}
    for algo in args.algos:
        mine = dict(values=args.values, average=args.average, kwargs=kwargs[algo])
        if algo in settings and settings[algo] != mine:
            parser.error(
                f"{args.output / 'learn' / algo} holds learning runs with other settings ({settings[algo]}); "
                f"choose another --output, or the same --values and --average"
            )
        settings[algo] = mine
    return kwargs, settings


def _learn(args: argparse.Namespace, preset: Preset, kwargs: dict[str, dict[str, Any]], executor: Executor | None) -> int:
    from sb3_tocla.experiments.learn import run_learning

    summary = run_learning(
        args.output,
        args.algos,
        kwargs,
        preset.learning_runs,
        preset.learning_episodes,
        preset.env_id,
        preset.env_kwargs,
        seed=args.seed,
        workers=args.workers,
        executor=executor,
        verbose=args.verbose,
    )
    last = ", ".join(f"{a} {v:.1f}" for a, v in summary["last_10"].items())
    print(
        f"learn: {summary['done']} runs finished now, {summary['skipped']} already done, {len(summary['failed'])} failed, "
        f"in {summary['seconds'] / 60:.1f} min; mean return of the last 10 episodes: {last}"
    )
    for run, error in summary["failed"].items():
        print(f"failed: {run}: {error}", file=sys.stderr)
    return 1 if summary["failed"] else 0
