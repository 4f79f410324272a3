"""
The command line of a GEGA hyper-parameter study on an SB3 algorithm (the paper, section V-A)::

    python -m sb3_tocla.tuning --algo TOCLA --env MountainCarContinuous-v0 --output runs/tocla --workers 2

(``sb3-tocla-tune`` takes the same arguments). It writes into ``--output``: ``checkpoint.jsonl``
(every finished run, as it finishes, under a header that records the GA's settings and what the
fitness is: algorithm, env, episodes, ...) and, at the end, ``result.json``. Run it again with
``--resume`` to continue a study that was stopped, without re-running what finished; a resume with
other settings is refused. Learning runs of children that can no longer be accepted stop early
(exact pruning, docs/gega.md); ``--no-prune`` runs them all to their end, with the same result.

Before the study it makes one model and learns one step, so that arguments that make no model that
runs (an env's or a model's argument out of range, ...) stop it with the model's own error. It
exits with status 1 when every evaluation of the study failed, and with 130 on Ctrl-C, which stops
the study at once and keeps the runs that finished.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import gega
from sb3_tocla.tuning.commands import (
    directory,
    env_id,
    finite_float,
    interrupted,
    json_object,
    non_negative_int,
    positive_int,
    stop_signals,
)
from sb3_tocla.tuning.sb3_fitness import ALGORITHMS, RESERVED_KWARGS, SB3Fitness
from sb3_tocla.tuning.search_spaces import middle_genome, paper_genes

__all__ = ["build_parser", "main"]

_EPILOG = (
    "Before the study one model is made and learns one step: arguments that make no model that runs stop the command "
    "with the model's error. Exit status 1: every evaluation failed. Ctrl-C stops the study at once (exit status 130; "
    "SIGTERM too, 143): the runs that finished are kept in the checkpoint, those cut short are not, and the same "
    "command with --resume goes on from there."
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`main`."""
    parser = argparse.ArgumentParser(
        prog="sb3-tocla-tune",
        description="Tune an algorithm's learning rates (and lambda) with GEGA, scoring each genome by Equ. 16.",
        epilog=_EPILOG,
    )
    parser.add_argument("--algo", required=True, type=str.upper, choices=list(ALGORITHMS), help="the algorithm to tune")
    parser.add_argument("--env", required=True, type=env_id, help="gymnasium environment id")
    parser.add_argument("--output", required=True, type=directory, help="folder of the checkpoint and the result")
    parser.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes (1: this process)")
    parser.add_argument("--resume", action="store_true", help="continue the study recorded in --output")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="the GA's seed (every run's seed derives from it)")
    parser.add_argument("--population", type=positive_int, default=8, help="population size P, >= 2 and >= --tournament")
    parser.add_argument("--generations", type=positive_int, default=400, help="generations T_max (one child each)")
    parser.add_argument("--tournament", type=positive_int, default=4, help="tournament size")
    parser.add_argument("--threshold", type=finite_float, default=None, help="T_threshold: may stop once the best reaches it")
    parser.add_argument(
        "--termination-generations",
        type=non_negative_int,
        default=0,
        help="T_gen: generations without improvement past the threshold",
    )
    parser.add_argument("--batch", type=positive_int, default=1, help="children bred and evaluated together")
    parser.add_argument("--episodes", type=positive_int, default=150, help="episodes E of each learning run")
    parser.add_argument("--repeats", type=positive_int, default=2, help="learning runs n per genome")
    parser.add_argument("--best", type=finite_float, default=100.0, help="B, the best possible return of an episode")
    parser.add_argument(
        "--fixed-kwargs",
        type=json_object,
        default={},
        help='constructor arguments of every model, as JSON, e.g. \'{"policy_kwargs": {"net_arch": [64, 64]}}\'',
    )
    parser.add_argument("--env-kwargs", type=json_object, default={}, help="keyword arguments of gymnasium.make, as JSON")
    parser.add_argument(
        "--no-prune",
        action="store_true",
        help="run every learning run to its end (default: stop those of children that can no longer be accepted)",
    )
    parser.add_argument("--verbose", type=int, choices=[0, 1], default=1, help="0 silent, 1 a progress bar")
    return parser


def _holds_study(checkpoint: Path) -> bool:
    # a checkpoint cut before its header was written holds nothing to resume
    return checkpoint.exists() and checkpoint.stat().st_size > 0


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run (or resume) a study and print its best genome.

    :param argv: the arguments (None: ``sys.argv[1:]``)
    :return: the exit status: 0; 1 when every evaluation failed; 130 on Ctrl-C, 143 on SIGTERM
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    checkpoint = args.output / "checkpoint.jsonl"
    try:
        with stop_signals():
            return _tune(parser, args, checkpoint)
    except KeyboardInterrupt as error:  # Ctrl-C, or SIGTERM (Terminated)
        if _holds_study(checkpoint):
            how = f"the finished runs are kept in {checkpoint}; run the command again with --resume to go on"
            return interrupted(parser.prog, how, error)
        return interrupted(parser.prog, "no study was started; run the command again", error)


def _tune(parser: argparse.ArgumentParser, args: argparse.Namespace, checkpoint: Path) -> int:
    if args.population < max(2, args.tournament):
        parser.error(f"argument --population: must be >= 2 and >= --tournament ({args.tournament}), got {args.population}")
    reserved = sorted(set(args.fixed_kwargs) & set(RESERVED_KWARGS))
    if reserved:
        parser.error(f"argument --fixed-kwargs: must not set {reserved}, which every run sets itself (the seeds: --seed)")
    if args.resume and not _holds_study(checkpoint):
        parser.error(f"argument --resume: {args.output} holds no study to resume (no {checkpoint.name}); leave --resume out")
    if not args.resume and _holds_study(checkpoint):
        parser.error(f"{args.output} holds a study ({checkpoint.name}): add --resume to go on with it, or another --output")
    fitness = SB3Fitness(
        args.algo,
        args.env,
        args.fixed_kwargs,
        episodes=args.episodes,
        repeats=args.repeats,
        best=args.best,
        env_kwargs=args.env_kwargs,
    )
    genes = paper_genes(args.algo)
    ga = gega.GEGA(
        genes,
        population_size=args.population,
        generations=args.generations,
        tournament_size=args.tournament,
        threshold=args.threshold,
        termination_generations=args.termination_generations,
        batch=args.batch,
        seed=args.seed,
    )
    try:
        fitness.check(middle_genome(genes))
    except Exception as error:  # any error of the env or the model is one of the arguments that made them
        parser.error(
            f"--algo {args.algo}, --env {args.env}, --env-kwargs and --fixed-kwargs make no model that runs: "
            f"{type(error).__name__}: {error}"
        )

    # what defines the fitness goes into the checkpoint's header with the GA's settings: a resumed
    # study cannot mix runs of another algorithm, env or budget
    metadata = dict(
        algo=args.algo,
        env=args.env,
        fixed_kwargs=args.fixed_kwargs,
        env_kwargs=args.env_kwargs,
        episodes=args.episodes,
        repeats=args.repeats,
        best=args.best,
    )
    try:
        result = gega.run(
            ga,
            fitness.as_fitness(),
            workers=args.workers,
            checkpoint=checkpoint,
            resume=args.resume,
            prune=not args.no_prune,
            verbose=args.verbose,
            metadata=metadata,
        )
    except gega.CheckpointMismatchError as error:
        parser.error(str(error))
    result.save(args.output / "result.json")
    failed = [e for e in result.evaluations if e["reused_from"] is None and e["errors"]]
    if failed:
        first = failed[0]["errors"][0]
        print(f"{len(failed)} of {result.n_evaluated} evaluations failed; the first: {first}", file=sys.stderr)
    print(f"result: {args.output / 'result.json'}")
    if len(failed) == result.n_evaluated:
        print("every evaluation failed: the study found nothing", file=sys.stderr)
        return 1
    print(
        f"best fitness: {result.best_fitness:.6g} ({result.n_evaluated} genomes evaluated, {result.n_pruned} of them pruned, "
        f"stop: {result.stop_reason})"
    )
    print(f"best genome: {json.dumps(result.best_genome)}")
    return 0
