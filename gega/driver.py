"""The driver: runs a :class:`~gega.core.GEGA` with an executor, a checkpoint and a progress bar."""

from __future__ import annotations

import json
import multiprocessing
import os
import time
import traceback
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from gega.checkpoint import Checkpoint, read
from gega.core import GEGA, Candidate
from gega.fitness import FitnessByApproximation, as_fitness, run_seed

__all__ = ["Result", "load_result", "run"]


@dataclass
class Result:
    """
    What a GEGA run found and how: loadable from its checkpoint alone (:func:`load_result`).

    :param settings: the GA's settings
    :param best_genome: the best genome of the final population
    :param best_fitness: its fitness
    :param evaluations: one dict per candidate, in the order the GA made them: ``index``,
        ``generation``, ``genome``, ``fitness``, ``reused_from`` (memory), ``parents``, ``seeds``,
        ``wall_time`` (seconds, summed over its runs), ``errors``, ``results`` (of each run)
    :param generations: per generation (0: the initial population) the population's ``best``,
        ``mean`` and ``std`` fitness (failed evaluations left out of mean and std, counted in ``failed``)
    :param population: the final population, ``genome`` and ``fitness`` per member
    :param stop_reason: ``"generations"``, ``"threshold"``, or ``"incomplete"`` for a checkpoint of
        a run that has not finished
    """

    settings: dict[str, Any]
    best_genome: dict[str, float] | None
    best_fitness: float | None
    evaluations: list[dict[str, Any]]
    generations: list[dict[str, float]]
    population: list[dict[str, Any]]
    stop_reason: str

    @property
    def n_evaluated(self) -> int:
        """How many genomes the fitness function ran for (the memory's reuses not counted)."""
        return sum(1 for e in self.evaluations if e["reused_from"] is None)

    def save(self, path: str | Path) -> None:
        """Write the result as JSON."""
        Path(path).write_text(json.dumps(asdict(self), indent=1))


Runs = dict[int, dict[int, dict]]  # candidate -> repeat -> its "run" record
Combined = dict[int, dict]  # candidate -> its "fitness" record


def _records_by_candidate(records: list[dict[str, Any]]) -> tuple[Runs, Combined]:
    runs: Runs = {}
    combined: Combined = {}
    for record in records:
        if record["type"] == "run":
            runs.setdefault(record["candidate"], {})[record["repeat"]] = record
        elif record["type"] == "fitness":
            combined[record["candidate"]] = record
    return runs, combined


def _result(ga: GEGA, runs: Runs, combined: Combined) -> Result:
    evaluations = []
    for c in ga.candidates:
        own = runs.get(c.index, {})
        evaluations.append(
            dict(
                index=c.index,
                generation=c.generation,
                genome=ga.genome(c),
                fitness=c.fitness,
                reused_from=c.reused_from,
                parents=list(c.parents) if c.parents else None,
                seeds=[own[r]["seed"] for r in sorted(own)],
                wall_time=sum(own[r]["wall_time"] or 0.0 for r in own),
                errors=[own[r]["error"] for r in sorted(own) if own[r]["error"]]
                + ([combined[c.index]["error"]] if combined.get(c.index, {}).get("error") else []),
                results=[own[r]["result"] for r in sorted(own)],
            )
        )
    best = ga.best if ga.population else None
    return Result(
        settings=ga.settings(),
        best_genome=ga.genome(best) if best else None,
        best_fitness=best.fitness if best else None,
        evaluations=evaluations,
        generations=list(ga.stats),
        population=[dict(genome=ga.genome(m), fitness=m.fitness, index=m.index) for m in ga.population],
        stop_reason=ga.stop_reason or "incomplete",
    )


def load_result(path: str | Path) -> Result:
    """
    The result of a run from its checkpoint alone, without the fitness function: the GA is
    replayed from its settings with the recorded fitness values.

    :param path: the checkpoint file
    :return: the result (``stop_reason="incomplete"`` when the run had not finished)
    """
    header, records, _ = read(path)
    ga = GEGA.from_settings(header["settings"])
    runs, combined = _records_by_candidate(records)
    while not ga.done:
        candidates = ga.ask()
        for c in candidates:
            if c.index in combined:
                ga.tell(c.index, combined[c.index]["fitness"])
        if any(c.index not in combined for c in candidates):
            break
    return _result(ga, runs, combined)


def _worker_init() -> None:
    # one thread per worker process, set before any numerical library starts its thread pool
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = "1"


def _timed_run(run_fn: Callable[[dict[str, float], int], Any], genome: dict[str, float], seed: int) -> tuple[Any, float]:
    start = time.perf_counter()
    result = run_fn(genome, seed)
    return result, time.perf_counter() - start


class _InlineExecutor(Executor):
    """Runs each task in this process when it is submitted (``workers=1``)."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as error:
            if isinstance(error, KeyboardInterrupt):
                raise
            future.set_exception(error)
        return future


def _progress(ga: GEGA, verbose: int):
    if verbose <= 0:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=ga.generations, desc="GEGA generations", unit="gen")


def run(
    ga: GEGA,
    fitness: Callable[[dict[str, float]], float] | FitnessByApproximation,
    *,
    workers: int = 1,
    executor: Executor | None = None,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    verbose: int = 1,
    metadata: dict[str, Any] | None = None,
) -> Result:
    """
    Run the GA to its end.

    Every run of every candidate is a task for the executor; results are written to the checkpoint
    as they finish, and told to the GA once all runs of a candidate are in. A run that raises, or
    whose worker dies, is recorded with its error and its genome gets the worst fitness. A dead
    worker breaks the driver's own pool and every task the pool held: those run again one at a time
    in a new pool, so that only the task whose worker dies is recorded as failed.

    :param ga: the genetic algorithm (a new one: the driver replays the checkpoint into it)
    :param fitness: ``fitness(genome) -> value``, or a :class:`~gega.FitnessByApproximation`
    :param workers: with no ``executor``: 1 runs in this process, N > 1 in a pool of N processes
    :param executor: any ``concurrent.futures.Executor`` (e.g. Dask's ``Client.get_executor()``)
    :param checkpoint: the checkpoint file (None: no checkpoint)
    :param resume: continue the run recorded in ``checkpoint`` without re-running what finished
    :param verbose: 0 silent, 1 a progress bar over generations with the current best
    :param metadata: what else defines the study (e.g. the fitness's env and budget), JSON-serialisable:
        written to the checkpoint's header, and on resume checked like the GA's settings
    :return: the result
    """
    if ga.candidates:
        raise ValueError("run() needs a GA that has not started (ga.candidates is not empty)")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if resume and checkpoint is None:
        raise ValueError("resume=True needs a checkpoint path")
    fit = as_fitness(fitness)
    header = dict(settings=ga.settings(), repeats=fit.repeats, metadata=metadata)
    log = Checkpoint(checkpoint, header, resume) if checkpoint else None
    runs, combined = _records_by_candidate(log.records if log else [])

    own_pool = executor is None and workers > 1
    if executor is None:
        executor = _make_pool(workers) if own_pool else _InlineExecutor()
    bar = _progress(ga, verbose)
    try:
        while not ga.done:
            candidates = ga.ask()
            to_run = []
            for c in candidates:
                if c.index in combined:
                    ga.tell(c.index, combined[c.index]["fitness"])
                else:
                    to_run.append(c)
            if to_run:
                executor = _evaluate(ga, fit, to_run, executor, own_pool, workers, runs, combined, log)
            if bar is not None and ga.population:
                bar.set_postfix(best=f"{ga.best.fitness:.6g}", refresh=False)
                bar.update(ga.generation - bar.n)
    finally:
        if bar is not None:
            bar.close()
        if own_pool:
            executor.shutdown(cancel_futures=True)
        if log:
            log.close()
    return _result(ga, runs, combined)


def _make_pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init)


def _tell_if_complete(
    ga: GEGA, fit: FitnessByApproximation, candidate: Candidate, runs: Runs, combined: Combined, log: Checkpoint | None
) -> None:
    """Once all runs of a candidate are recorded: combine them, record the fitness, tell the GA."""
    own = runs.get(candidate.index, {})
    if len(own) < fit.repeats:
        return
    value, error = ga.worst_fitness, None
    if not any(r["error"] for r in own.values()):
        try:
            value = float(fit.combine([own[r]["result"] for r in range(fit.repeats)]))
        except Exception as failure:  # a combine that fails is a failed evaluation, recorded as such
            error = "combine: " + "".join(traceback.format_exception_only(failure)).strip()
    record = dict(type="fitness", candidate=candidate.index, fitness=value, error=error)
    if log:
        log.write(record)
    combined[candidate.index] = record
    ga.tell(candidate.index, value)


def _evaluate(
    ga: GEGA,
    fit: FitnessByApproximation,
    candidates: list[Candidate],
    executor: Executor,
    own_pool: bool,
    workers: int,
    runs: Runs,
    combined: Combined,
    log: Checkpoint | None,
) -> Executor:
    """Run the candidates' missing runs, record each as it finishes, tell the GA; returns the executor to go on with."""
    tasks = []
    for c in candidates:
        missing = [r for r in range(fit.repeats) if r not in runs.get(c.index, {})]
        tasks += [(c, r, run_seed(ga.seed, c.index, r)) for r in missing]
        if not missing:  # every run was recorded before a kill, the fitness line was not
            _tell_if_complete(ga, fit, c, runs, combined, log)

    def record(c: Candidate, repeat: int, seed: int, result: Any, error: str | None, wall_time: float | None) -> None:
        entry = dict(type="run", candidate=c.index, repeat=repeat, seed=seed, result=result, error=error, wall_time=wall_time)
        if log:
            log.write(entry)
        runs.setdefault(c.index, {})[repeat] = entry
        _tell_if_complete(ga, fit, c, runs, combined, log)

    def submit(c: Candidate, seed: int) -> Future:
        try:
            return executor.submit(_timed_run, fit.run, ga.genome(c), seed)
        except BrokenProcessPool as error:
            future: Future = Future()
            future.set_exception(error)
            return future

    def collect(future: Future, c: Candidate, repeat: int, seed: int, retry_lost: bool) -> bool:
        """Record a finished task; False if its worker died (then it is recorded only if not ``retry_lost``)."""
        try:
            result, wall_time = future.result()
        except BrokenProcessPool:
            if not retry_lost:
                record(c, repeat, seed, None, "the worker process died", None)
            return False
        except Exception as error:  # recorded; the genome gets the worst fitness
            record(c, repeat, seed, None, "".join(traceback.format_exception_only(error)).strip(), None)
        else:
            record(c, repeat, seed, result, None, wall_time)
        return True

    futures = {submit(c, seed): (c, r, seed) for c, r, seed in tasks}
    lost = []
    pending = set(futures)
    while pending:
        finished, pending = wait(pending, return_when="FIRST_COMPLETED")
        for future in sorted(finished, key=lambda f: (futures[f][0].index, futures[f][1])):
            if not collect(future, *futures[future], retry_lost=own_pool):
                lost.append(futures[future])
    # A dead worker breaks the whole pool, and every task it held fails with it: retry those one
    # at a time in a new pool, so that only the task that kills its worker is recorded as failed.
    broken = bool(lost)
    for c, repeat, seed in lost:
        if broken:
            executor.shutdown(cancel_futures=True)
            executor = _make_pool(workers)
        broken = not collect(submit(c, seed), c, repeat, seed, retry_lost=False)
    if broken:
        executor.shutdown(cancel_futures=True)
        executor = _make_pool(workers)
    return executor
