"""The optimisation experiment (the paper, section VI-A): N GEGA studies per algorithm over its paper search space."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import gega
from sb3_tocla.experiments.layout import optimise_run_dir
from sb3_tocla.experiments.presets import Preset
from sb3_tocla.experiments.summary import mean_std
from sb3_tocla.tuning.sb3_fitness import SB3Fitness
from sb3_tocla.tuning.search_spaces import paper_genes

__all__ = ["run_optimisation", "study"]

# the best possible return of an episode of MountainCarContinuous-v0 (Equ. 16's B)
_BEST_RETURN = 100.0


def study(algo: str, run: int, preset: Preset, kwargs: dict[str, Any], seed: int) -> tuple[gega.GEGA, SB3Fitness, dict]:
    """
    The GA, the fitness and the checkpoint metadata of optimisation run ``run`` of ``algo``.

    :param algo: the algorithm
    :param run: the run's number, from 0; the GA's seed is ``seed + run``
    :param preset: the experiment's scale
    :param kwargs: constructor arguments every genome's models get (the variant)
    :param seed: the seed of run 0
    :return: ``(ga, fitness, metadata)``
    """
    fitness = SB3Fitness(
        algo,
        preset.env_id,
        kwargs,
        episodes=preset.optimisation_episodes,
        repeats=preset.repeats,
        best=_BEST_RETURN,
        env_kwargs=preset.env_kwargs,
    )
    ga = gega.GEGA(
        paper_genes(algo),
        population_size=preset.population,
        generations=preset.generations,
        tournament_size=preset.tournament,
        seed=seed + run,
    )
    metadata = dict(
        algo=algo,
        env=preset.env_id,
        env_kwargs=preset.env_kwargs,
        fixed_kwargs=kwargs,
        episodes=preset.optimisation_episodes,
        repeats=preset.repeats,
        best=_BEST_RETURN,
    )
    return ga, fitness, metadata


def _evaluations_done(checkpoint: Path) -> int:
    try:
        return checkpoint.read_bytes().count(b'"type": "fitness"')
    except FileNotFoundError:
        return 0


def run_optimisation(
    output: Path,
    algos: Sequence[str],
    preset: Preset,
    kwargs: dict[str, dict[str, Any]],
    seed: int = 0,
    workers: int = 1,
    executor: Executor | None = None,
    prune: bool = True,
    verbose: int = 1,
) -> dict[str, Any]:
    """
    Run (or resume) every optimisation run of every algorithm; finished runs are skipped.

    With local workers, ``workers // repeats`` studies run at a time, each with its own pool of
    ``repeats`` processes (at least one study, with ``workers`` processes). With an ``executor``
    (a Dask cluster), every study runs at once and they all share it.

    :param output: the experiment's folder
    :param algos: the algorithms
    :param preset: the experiment's scale
    :param kwargs: per algorithm, the constructor arguments of every model (the variant)
    :param seed: the GA seed of run 0 (run i: ``seed + i``)
    :param workers: parallel worker processes when no ``executor`` is given
    :param executor: any ``concurrent.futures.Executor``
    :param prune: stop the learning runs of children that can no longer be accepted (same result)
    :param verbose: 0 silent, 1 a progress bar over genome evaluations and a summary line
    :return: ``done``, ``skipped``, ``seconds``, and ``best`` (per algorithm, the mean and std of the
        best fitness over its finished runs)
    """
    started = time.perf_counter()
    jobs = [(a, r) for a in algos for r in range(preset.optimisation_runs)]
    todo = [(a, r) for a, r in jobs if not (optimise_run_dir(output, a, r) / "result.json").exists()]
    per_study = preset.population + preset.generations
    bar = None
    if verbose > 0 and todo:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=per_study * len(todo), desc="genome evaluations", unit="genome")
        except ImportError:
            bar = None

    # local workers: repeats processes per study, as many studies as the workers allow; Dask: all at once
    concurrent = len(todo) if executor is not None else max(1, workers // preset.repeats)
    local_workers = max(1, min(workers, preset.repeats)) if concurrent > 1 else workers

    def one(algo: str, run: int) -> None:
        ga, fitness, metadata = study(algo, run, preset, kwargs[algo], seed)
        folder = optimise_run_dir(output, algo, run)
        checkpoint = folder / "checkpoint.jsonl"
        result = gega.run(
            ga,
            fitness.as_fitness(),
            workers=local_workers,
            executor=executor,
            checkpoint=checkpoint,
            resume=checkpoint.exists(),
            prune=prune,
            verbose=0,
            metadata=metadata,
        )
        result.save(folder / "result.json")

    stop = threading.Event()

    def poll() -> None:
        while not stop.wait(3.0):
            if bar is not None:
                done = sum(
                    min(per_study, _evaluations_done(optimise_run_dir(output, a, r) / "checkpoint.jsonl")) for a, r in todo
                )
                bar.update(done - bar.n)

    poller = threading.Thread(target=poll, daemon=True)
    poller.start()
    try:
        with ThreadPoolExecutor(max(1, min(concurrent, len(todo)))) as threads:
            for future in [threads.submit(one, a, r) for a, r in todo]:
                future.result()
    finally:
        stop.set()
        poller.join()
        if bar is not None:
            bar.update(bar.total - bar.n)
            bar.close()

    best = {}
    for algo in algos:
        values = []
        for run in range(preset.optimisation_runs):
            path = optimise_run_dir(output, algo, run) / "result.json"
            if path.exists():
                values.append(gega.load_result(path.with_name("checkpoint.jsonl")).best_fitness)
        best[algo] = mean_std(values) if values else (math.nan, math.nan)
    return dict(done=len(todo), skipped=len(jobs) - len(todo), seconds=time.perf_counter() - started, best=best)
