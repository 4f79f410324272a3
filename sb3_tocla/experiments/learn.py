"""The performance experiment (the paper, section VI-B): M learning runs of E episodes per algorithm."""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np

from sb3_tocla import registry
from sb3_tocla.experiments.layout import learn_run_path, optimise_run_dir, write_json_atomic
from sb3_tocla.experiments.summary import select_hyperparameters
from sb3_tocla.tuning.commands import ignore_sigint, terminate_pool
from sb3_tocla.tuning.episodes import check_run, train_for_episodes

__all__ = ["VALUE_SOURCES", "check_learning_run", "hyperparameters", "learning_run", "read_learning_run", "run_learning"]

#: where the learning runs' hyper-parameters come from
VALUE_SOURCES = ("paper", "optimised")

_COLUMNS = ("episode", "return", "length", "wall_time")


def hyperparameters(output: Path, algo: str, values: str, average: str, optimisation_runs: int) -> dict[str, float]:
    """
    The hyper-parameters of an algorithm's learning runs.

    :param output: the experiment's folder (read for ``values="optimised"``)
    :param algo: the algorithm
    :param values: ``"paper"``: the means of the paper's Table III; ``"optimised"``: the mean of the
        best genomes of the optimisation runs in ``output`` (all ``optimisation_runs`` must have finished)
    :param average: for ``"optimised"``: ``"arithmetic"`` or ``"log"``, see
        :func:`~sb3_tocla.experiments.summary.select_hyperparameters`
    :param optimisation_runs: how many optimisation runs the preset has
    :return: constructor arguments, gene name -> value
    """
    if values == "paper":
        return registry.ALGORITHMS[algo].paper_values()
    if values != "optimised":
        raise ValueError(f"values must be one of {VALUE_SOURCES}, got {values!r}")
    import gega

    genomes, missing = [], []
    for run in range(optimisation_runs):
        checkpoint = optimise_run_dir(output, algo, run) / "checkpoint.jsonl"
        result = gega.load_result(checkpoint) if checkpoint.exists() else None
        if result is None or result.stop_reason == "incomplete" or result.best_genome is None:
            missing.append(run)
        else:
            genomes.append(result.best_genome)
    if missing:
        raise FileNotFoundError(
            f"--values optimised needs every optimisation run of {algo}; runs {missing} have not finished in "
            f"{output / 'optimise' / algo} (run the optimise subcommand first)"
        )
    return select_hyperparameters(genomes, average)


def learning_run(
    algo: str, kwargs: dict[str, Any], seed: int, episodes: int, env_id: str, env_kwargs: dict[str, Any]
) -> dict[str, list[float]]:
    """
    One learning run: a fresh env and model, trained for ``episodes`` episodes by
    :func:`~sb3_tocla.tuning.episodes.train_for_episodes`, the routine that scores a genome in the
    tuning too (so a learning-rate schedule runs the same in both).

    :param algo: one of :data:`sb3_tocla.registry.ALGORITHMS`
    :param kwargs: constructor arguments (hyper-parameters and variant)
    :param seed: the seed of the model and the env
    :param episodes: the episodes to learn for
    :param env_id: the gymnasium environment
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :return: per episode, in order: ``returns``, ``lengths`` and ``wall_times`` (seconds since learning started)
    """
    run = train_for_episodes(registry.ALGORITHMS[algo].algorithm_class, env_id, kwargs, seed, episodes, env_kwargs)
    return dict(returns=run.returns, lengths=run.lengths, wall_times=[round(t, 3) for t in run.wall_times])


def check_learning_run(algo: str, kwargs: dict[str, Any], seed: int, env_id: str, env_kwargs: dict[str, Any]) -> None:
    """
    Make the model of a learning run and learn one step (:func:`~sb3_tocla.tuning.episodes.check_run`),
    so that arguments that make no model that runs stop the experiment with the model's error before any run.

    :param algo: one of :data:`sb3_tocla.registry.ALGORITHMS`
    :param kwargs: constructor arguments (hyper-parameters and variant)
    :param seed: the seed of the model and the env
    :param env_id: the gymnasium environment
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :raises Exception: whatever the env or the model raises
    """
    check_run(registry.ALGORITHMS[algo].algorithm_class, env_id, kwargs, seed, env_kwargs)


def _write_run(path: Path, run: dict[str, list[float]]) -> None:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(_COLUMNS)
    for e, (r, n, t) in enumerate(zip(run["returns"], run["lengths"], run["wall_times"], strict=True)):
        writer.writerow((e, repr(r), n, t))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text.getvalue())
    os.replace(tmp, path)  # a crash leaves no half-written run


def read_learning_run(path: Path) -> dict[str, np.ndarray]:
    """
    A learning run written by :func:`run_learning`.

    :param path: its CSV file
    :return: ``returns``, ``lengths`` and ``wall_times``, one entry per episode
    """
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or list(rows[0]) != list(_COLUMNS):
        raise ValueError(f"{path} is not a learning run (columns {list(_COLUMNS)} expected)")
    return dict(
        returns=np.array([float(r["return"]) for r in rows]),
        lengths=np.array([int(r["length"]) for r in rows]),
        wall_times=np.array([float(r["wall_time"]) for r in rows]),
    )


def run_learning(
    output: Path,
    algos: Sequence[str],
    kwargs: dict[str, dict[str, Any]],
    runs: int,
    episodes: int,
    env_id: str,
    env_kwargs: dict[str, Any],
    seed: int = 0,
    workers: int = 1,
    executor: Executor | None = None,
    verbose: int = 1,
) -> dict[str, Any]:
    """
    The learning runs of every algorithm, written one CSV per finished run; runs already written are skipped.

    Run k of every algorithm has seed ``seed + k``: the algorithms are compared on the same seeds.
    A run that fails is recorded next to its CSV (``run_<k>.error.txt``) and the others go on. On
    Ctrl-C (KeyboardInterrupt) the runs cut short are dropped, the workers of the pool made here are
    killed, the tasks given to an ``executor`` are cancelled, and the KeyboardInterrupt is raised again.

    :param output: the experiment's folder
    :param algos: the algorithms
    :param kwargs: per algorithm, its constructor arguments
    :param runs: M, the runs per algorithm
    :param episodes: E, the episodes of each run
    :param env_id: the gymnasium environment
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :param seed: the seed of run 0
    :param workers: with no ``executor``: parallel worker processes (1: this process)
    :param executor: any ``concurrent.futures.Executor`` (e.g. a Dask client's)
    :param verbose: 0 silent, 1 a progress bar and a summary line
    :return: ``done`` (runs run now), ``skipped`` (already written), ``failed`` (errors by run),
        ``seconds`` and ``last_10`` (per algorithm, the mean return of the last 10 episodes over its runs)
    """
    started = time.perf_counter()
    todo = [(a, k) for a in algos for k in range(runs) if not learn_run_path(output, a, k).exists()]
    skipped = len(algos) * runs - len(todo)
    failed: dict[str, str] = {}
    bar = _bar(len(todo), "learning runs", verbose)
    own_pool = executor is None and workers > 1 and len(todo) > 1
    # its workers leave Ctrl-C to this process, which kills them
    pool = ProcessPoolExecutor(workers, initializer=ignore_sigint) if own_pool else executor

    def finish(algo: str, run: int, get_result: Callable[[], dict[str, list[float]]]) -> None:
        # get_result runs the learning run here, or collects it from its future
        path = learn_run_path(output, algo, run)
        try:
            result = get_result()
        except Exception as error:  # a failing run loses no other run
            failed[f"{algo}/{run}"] = f"{type(error).__name__}: {error}"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.with_name(path.stem + ".error.txt").write_text(failed[f"{algo}/{run}"] + "\n")
        else:
            _write_run(path, result)
            path.with_name(path.stem + ".error.txt").unlink(missing_ok=True)  # an earlier failure, now run
            if bar is not None:
                bar.set_postfix_str(f"{algo} run {run}: last-10 mean {np.mean(result['returns'][-10:]):.1f}", refresh=False)
        if bar is not None:
            bar.update(1)

    futures: dict[Future, tuple[str, int]] = {}
    try:
        if pool is None:
            for algo, run in todo:
                finish(algo, run, lambda a=algo, r=run: learning_run(a, kwargs[a], seed + r, episodes, env_id, env_kwargs))
        else:
            for algo, run in todo:
                futures[pool.submit(learning_run, algo, kwargs[algo], seed + run, episodes, env_id, env_kwargs)] = (algo, run)
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, return_when="FIRST_COMPLETED")
                for future in finished:
                    finish(*futures[future], future.result)
    except BaseException:
        # Ctrl-C or an error here: what runs is cut short, not waited for
        if own_pool:
            terminate_pool(pool)  # type: ignore[arg-type]
        for future in futures:
            future.cancel()
        raise
    else:
        if own_pool:
            pool.shutdown()  # type: ignore[union-attr]
    finally:
        if bar is not None:
            bar.close()

    last_10 = {}
    for algo in algos:
        paths = [learn_run_path(output, algo, k) for k in range(runs)]
        finals = [read_learning_run(p)["returns"][-10:].mean() for p in paths if p.exists()]
        last_10[algo] = float(np.mean(finals)) if finals else math.nan
    summary = dict(
        done=len(todo) - len(failed), skipped=skipped, failed=failed, seconds=time.perf_counter() - started, last_10=last_10
    )
    write_json_atomic(output / "learn" / "last_summary.json", summary)
    return summary


def _bar(total: int, description: str, verbose: int):
    if verbose <= 0 or total == 0:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=description, unit="run")
