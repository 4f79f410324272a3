"""
The command line of a GEGA hyper-parameter study on an SB3 algorithm (the paper, section V-A)::

    python -m sb3_tocla.tuning --algo TOCLA --env MountainCarContinuous-v0 --output runs/tocla --workers 2

(``sb3-tocla-tune`` takes the same arguments). It writes into ``--output``: ``checkpoint.jsonl``
(every finished run, as it finishes, under a header that records the GA's settings and what the
fitness is: algorithm, env, episodes, ...) and, at the end, ``result.json``. Run it again with
``--resume`` to continue a study that was stopped, without re-running what finished; a resume with
other settings is refused. Learning runs of children that can no longer be accepted stop early
(exact pruning, docs/gega.md); ``--no-prune`` runs them all to their end, with the same result.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gega
from sb3_tocla.tuning.sb3_fitness import ALGORITHMS, SB3Fitness
from sb3_tocla.tuning.search_spaces import paper_genes

__all__ = ["build_parser", "main"]


def json_object(text: str) -> dict[str, Any]:
    """An argparse type: a JSON object, as a dict."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not valid JSON ({error}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`main`."""
    parser = argparse.ArgumentParser(
        prog="sb3-tocla-tune",
        description="Tune an algorithm's learning rates (and lambda) with GEGA, scoring each genome by Equ. 16.",
    )
    parser.add_argument("--algo", required=True, type=str.upper, choices=list(ALGORITHMS), help="the algorithm to tune")
    parser.add_argument("--env", required=True, help="gymnasium environment id")
    parser.add_argument("--output", required=True, type=Path, help="folder of the checkpoint and the result")
    parser.add_argument("--workers", type=int, default=1, help="parallel worker processes (1: this process)")
    parser.add_argument("--resume", action="store_true", help="continue the study recorded in --output")
    parser.add_argument("--seed", type=int, default=0, help="the GA's seed (every run's seed derives from it)")
    parser.add_argument("--population", type=int, default=8, help="population size P")
    parser.add_argument("--generations", type=int, default=400, help="generations T_max (one child each)")
    parser.add_argument("--tournament", type=int, default=4, help="tournament size")
    parser.add_argument("--threshold", type=float, default=None, help="T_threshold: may stop once the best reaches it")
    parser.add_argument(
        "--termination-generations", type=int, default=0, help="T_gen: generations without improvement past the threshold"
    )
    parser.add_argument("--batch", type=int, default=1, help="children bred and evaluated together")
    parser.add_argument("--episodes", type=int, default=150, help="episodes E of each learning run")
    parser.add_argument("--repeats", type=int, default=2, help="learning runs n per genome")
    parser.add_argument("--best", type=float, default=100.0, help="B, the best possible return of an episode")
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
    parser.add_argument("--verbose", type=int, default=1, help="0 silent, 1 a progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run (or resume) a study and print its best genome.

    :param argv: the arguments (None: ``sys.argv[1:]``)
    :return: the exit status, 0
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        fitness = SB3Fitness(
            args.algo,
            args.env,
            args.fixed_kwargs,
            episodes=args.episodes,
            repeats=args.repeats,
            best=args.best,
            env_kwargs=args.env_kwargs,
        )
        ga = gega.GEGA(
            paper_genes(args.algo),
            population_size=args.population,
            generations=args.generations,
            tournament_size=args.tournament,
            threshold=args.threshold,
            termination_generations=args.termination_generations,
            batch=args.batch,
            seed=args.seed,
        )
        if args.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {args.workers}")
    except ValueError as error:
        parser.error(str(error))

    # what defines the fitness goes into the checkpoint's header with the GA's settings: a resumed
    # study cannot mix runs of another algorithm, env or budget
    output: Path = args.output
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
            checkpoint=output / "checkpoint.jsonl",
            resume=args.resume,
            prune=not args.no_prune,
            verbose=args.verbose,
            metadata=metadata,
        )
    except (FileExistsError, gega.CheckpointMismatchError) as error:
        parser.error(str(error))
    result.save(output / "result.json")
    print(
        f"best fitness: {result.best_fitness:.6g} ({result.n_evaluated} genomes evaluated, {result.n_pruned} of them pruned, "
        f"stop: {result.stop_reason})"
    )
    print(f"best genome: {json.dumps(result.best_genome)}")
    print(f"result: {output / 'result.json'}")
    return 0
