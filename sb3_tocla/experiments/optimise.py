"""The optimisation experiment (the paper, section VI-A): N GEGA studies per algorithm over its paper search space."""

from __future__ import annotations

import math
import os
import pickle
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, Executor, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

import gega
from sb3_tocla.experiments.layout import optimise_run_dir
from sb3_tocla.experiments.presets import Preset
from sb3_tocla.experiments.summary import mean_std
from sb3_tocla.tuning.commands import EXIT_INTERRUPTED, ChildProcesses, StoppableExecutor
from sb3_tocla.tuning.sb3_fitness import SB3Fitness
from sb3_tocla.tuning.search_spaces import middle_genome, paper_genes

__all__ = ["check_model", "run_optimisation", "study", "study_process"]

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


def check_model(algo: str, preset: Preset, kwargs: dict[str, Any]) -> None:
    """
    Make one model of an algorithm's studies and learn one step (:meth:`SB3Fitness.check`), so that
    arguments that make no model that runs stop the experiment with the model's error before any study.

    :param algo: the algorithm
    :param preset: the experiment's scale
    :param kwargs: the constructor arguments of every model (the variant)
    :raises Exception: whatever the env or the model raises
    """
    _, fitness, _ = study(algo, 0, preset, kwargs, 0)
    fitness.check(middle_genome(paper_genes(algo)))


def _holds_study(checkpoint: Path) -> bool:
    # a checkpoint cut before its header was written holds nothing to resume
    return checkpoint.exists() and checkpoint.stat().st_size > 0


def _run_study(
    output: Path,
    algo: str,
    run: int,
    preset: Preset,
    kwargs: dict[str, Any],
    seed: int,
    workers: int,
    executor: Executor | None,
    prune: bool,
) -> None:
    # one study, resumed from its checkpoint if it has one; its result.json marks it finished
    ga, fitness, metadata = study(algo, run, preset, kwargs, seed)
    folder = optimise_run_dir(output, algo, run)
    checkpoint = folder / "checkpoint.jsonl"
    result = gega.run(
        ga,
        fitness.as_fitness(),
        workers=workers,
        executor=executor,
        checkpoint=checkpoint,
        resume=_holds_study(checkpoint),
        prune=prune,
        verbose=0,
        metadata=metadata,
    )
    result.save(folder / "result.json")


def _stop_with_parent(parent: int) -> None:
    # a study process whose command is gone (killed outright) stops as if the command had stopped it
    while os.getppid() == parent:
        time.sleep(1.0)
    os.kill(os.getpid(), signal.SIGTERM)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def study_process() -> None:
    """
    The entry of a study process of :func:`run_optimisation`: runs the study pickled on its standard
    input in its main thread, where SIGTERM, the command's request to stop, stops :func:`gega.run`
    as Ctrl-C does (until this is called, SIGTERM ends the process before it has written anything).
    """
    signal.signal(signal.SIGTERM, _raise_interrupt)
    parent, settings = pickle.load(sys.stdin.buffer)
    threading.Thread(target=_stop_with_parent, args=(parent,), daemon=True).start()
    try:
        _run_study(**settings)
    except KeyboardInterrupt:
        sys.exit(EXIT_INTERRUPTED)


def _run_in_threads(
    jobs: Sequence[tuple[str, int]], threads: int, task: Callable[[str, int], None], stop: Callable[[], None]
) -> None:
    # runs task(algo, run) for every job, threads at a time; on any error, Ctrl-C included, stop() makes the
    # tasks still running return (a Ctrl-C reaches the main thread alone), and none starts after it
    with ThreadPoolExecutor(threads) as pool:
        try:
            futures = [pool.submit(task, algo, run) for algo, run in jobs]
            wait(futures, return_when=FIRST_EXCEPTION)
            for future in futures:
                future.result()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            stop()
            raise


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
    ``repeats`` processes (at least one study, with ``workers`` processes). One study at a time runs
    in this process; several run in processes of their own, each running :func:`gega.run` in its
    main thread. With an ``executor`` (a Dask cluster), every study runs at once and they all share it.

    On Ctrl-C (KeyboardInterrupt) every study stops at once, as :func:`gega.run` does (its
    checkpoint keeps the runs that finished, and the study goes on from there when this is called
    again), no study starts, and the KeyboardInterrupt is raised again.

    :param output: the experiment's folder
    :param algos: the algorithms
    :param preset: the experiment's scale
    :param kwargs: per algorithm, the constructor arguments of every model (the variant)
    :param seed: the GA seed of run 0 (run i: ``seed + i``)
    :param workers: parallel worker processes when no ``executor`` is given
    :param executor: any ``concurrent.futures.Executor``
    :param prune: stop the learning runs of children that can no longer be accepted (same result)
    :param verbose: 0 silent, 1 a progress bar over genome evaluations and a summary line
    :return: ``done``, ``skipped``, ``seconds``, ``best`` (per algorithm, the mean and std of the
        best fitness over its finished runs) and ``failed`` (the finished runs, as ``"ALGO/run"``,
        of which every evaluation failed, left out of ``best``)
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
    concurrent = max(1, min(len(todo), len(todo) if executor is not None else workers // preset.repeats))
    local_workers = max(1, min(workers, preset.repeats)) if concurrent > 1 else workers

    def settings(algo: str, run: int) -> dict[str, Any]:
        return dict(
            output=output,
            algo=algo,
            run=run,
            preset=preset,
            kwargs=kwargs[algo],
            seed=seed,
            workers=local_workers,
            executor=None,
            prune=prune,
        )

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
        if executor is not None:
            # gega.run in threads, which a Ctrl-C does not reach: the shared executor fails their tasks instead
            stoppable = StoppableExecutor(executor)
            _run_in_threads(
                todo, concurrent, lambda a, r: _run_study(**{**settings(a, r), "executor": stoppable}), stoppable.stop
            )
        elif concurrent == 1:
            for algo, run in todo:  # here, where a Ctrl-C reaches gega.run
                _run_study(**settings(algo, run))
        else:
            children = ChildProcesses()

            def in_a_process(algo: str, run: int) -> None:
                code = children.run(
                    [sys.executable, "-c", "from sb3_tocla.experiments.optimise import study_process; study_process()"],
                    input=pickle.dumps((os.getpid(), settings(algo, run))),
                )
                if code not in (0, None):
                    raise RuntimeError(f"optimisation run {run} of {algo} failed (exit status {code}): its error is above")

            # SIGTERM stops a study as Ctrl-C does (study_process); what is left after a few seconds is killed
            _run_in_threads(todo, concurrent, in_a_process, lambda: children.stop(signal.SIGTERM, grace=5.0))
        if bar is not None:
            bar.update(bar.total - bar.n)  # the genomes the memory skipped have no fitness line to count
    finally:
        stop.set()
        poller.join()
        if bar is not None:
            bar.close()

    best, failed = {}, []
    for algo in algos:
        values = []
        for run in range(preset.optimisation_runs):
            path = optimise_run_dir(output, algo, run) / "result.json"
            if path.exists():
                result = gega.load_result(path.with_name("checkpoint.jsonl"))
                evaluated = [e for e in result.evaluations if e["reused_from"] is None]
                if evaluated and all(e["errors"] for e in evaluated):
                    failed.append(f"{algo}/{run}")  # its best fitness is the worst one: left out of the mean
                else:
                    values.append(result.best_fitness)
        best[algo] = mean_std(values) if values else (math.nan, math.nan)
    return dict(done=len(todo), skipped=len(jobs) - len(todo), seconds=time.perf_counter() - started, best=best, failed=failed)
