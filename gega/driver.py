"""The driver: runs a :class:`~gega.core.GEGA` with an executor, a checkpoint and a progress bar."""

from __future__ import annotations

import json
import math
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
from gega.fitness import FitnessByApproximation, Pruned, PruningError, as_fitness, run_seed

__all__ = ["Result", "load_result", "run"]


@dataclass
class Result:
    """
    What a GEGA run found and how: loadable from its checkpoint alone (:func:`load_result`).

    :param settings: the GA's settings
    :param best_genome: the best genome of the final population
    :param best_fitness: its fitness
    :param evaluations: one dict per candidate, in the order the GA made them: ``index``,
        ``generation``, ``genome``, ``fitness`` (a bound when ``pruned``), ``pruned``, ``stop_at``
        (the fitness it had to beat to be accepted), ``accepted`` (whether it replaced its worse
        parent; None for the initial population), ``reused_from`` (memory), ``parents``, ``seeds``,
        ``wall_time`` (seconds, summed over its runs), ``errors``, ``results`` (of each run: a pruned
        run's partial result)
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

    @property
    def n_pruned(self) -> int:
        """How many of those were pruned: their runs stopped early, their fitness is a bound."""
        return sum(1 for e in self.evaluations if e["reused_from"] is None and e["pruned"])

    def save(self, path: str | Path) -> None:
        """Write the result as JSON."""
        Path(path).write_text(json.dumps(asdict(self), indent=1))


class _Records:
    """
    The checkpoint's records, looked up for a candidate when the GA asks for it.

    Later records supersede earlier ones. A record is used only for the genome it was made for (a
    study replayed after pruning was turned off may breed other genomes under the same index), and a
    pruned one only where its bound settles the request (never for a request with no ``stop_at``).
    """

    def __init__(self, ga: GEGA, repeats: int, records: list[dict[str, Any]]) -> None:
        self.ga = ga
        self.repeats = repeats
        self.runs: dict[tuple[int, int], list[dict[str, Any]]] = {}
        self.fitness: dict[int, list[dict[str, Any]]] = {}
        self.pruning_off: str | None = None
        for record in records:
            self.add(record)

    def add(self, record: dict[str, Any]) -> None:
        if record["type"] == "run":
            self.runs.setdefault((record["candidate"], record["repeat"]), []).append(record)
        elif record["type"] == "fitness":
            self.fitness.setdefault(record["candidate"], []).append(record)
        elif record["type"] == "pruning_off":
            self.pruning_off = record["reason"]

    @staticmethod
    def _same_genome(record: dict[str, Any], genome: dict[str, float]) -> bool:
        return record.get("genome", genome) == genome  # checkpoints written before pruning have no genome

    def fitness_for(self, candidate: Candidate, genome: dict[str, float], stop_at: float | None) -> dict[str, Any] | None:
        """The latest fitness record that answers this request, if any."""
        for record in reversed(self.fitness.get(candidate.index, [])):
            if self._same_genome(record, genome) and (
                not record.get("pruned") or self.ga._settles(record["fitness"], stop_at)
            ):
                return record
        return None

    def run_for(
        self, candidate: Candidate, repeat: int, genome: dict[str, float], stop_at: float | None
    ) -> dict[str, Any] | None:
        """The latest run record that answers this request, if any (a pruned run proved its own ``stop_at``)."""
        for record in reversed(self.runs.get((candidate.index, repeat), [])):
            if self._same_genome(record, genome) and (
                not record.get("pruned") or self.ga._settles(record["stop_at"], stop_at)
            ):
                return record
        return None

    def final_runs(self, candidate: Candidate, genome: dict[str, float]) -> list[dict[str, Any]]:
        """The latest run of each repeat for this genome, in repeat order."""
        latest = []
        for repeat in range(self.repeats):
            same = [r for r in self.runs.get((candidate.index, repeat), []) if self._same_genome(r, genome)]
            if not same:
                break
            latest.append(same[-1])
        return latest

    def combine_error(self, candidate: Candidate, genome: dict[str, float]) -> str | None:
        same = [r for r in self.fitness.get(candidate.index, []) if self._same_genome(r, genome)]
        return same[-1]["error"] if same else None


def _stop_at(ga: GEGA, candidate: Candidate, pruning: bool) -> float | None:
    """
    The ``stop_at`` to evaluate a candidate with: None without pruning. With pruning every run gets
    one, the worst fitness where it may not stop (the initial population; a pruned genome whose true
    fitness is asked for), so that every run of the study checks the assumption its bound rests on.
    """
    if not pruning:
        return None
    return ga.worst_fitness if candidate.pruned or candidate.stop_at is None else candidate.stop_at


def _result(ga: GEGA, records: _Records) -> Result:
    evaluations = []
    for c in ga.candidates:
        genome = ga.genome(c)
        own = records.final_runs(c, genome) if c.evaluated else []
        combine_error = records.combine_error(c, genome) if c.evaluated else None
        evaluations.append(
            dict(
                index=c.index,
                generation=c.generation,
                genome=genome,
                fitness=c.fitness,
                pruned=c.pruned,
                stop_at=c.stop_at,
                accepted=c.accepted,
                reused_from=c.reused_from,
                parents=list(c.parents) if c.parents else None,
                seeds=[r["seed"] for r in own],
                wall_time=sum(r["wall_time"] or 0.0 for r in own),
                errors=[r["error"] for r in own if r["error"]] + ([combine_error] if combine_error else []),
                results=[r["result"] for r in own],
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
    replayed from its settings with the recorded fitness values (bounds for pruned genomes).

    :param path: the checkpoint file
    :return: the result (``stop_reason="incomplete"`` when the run had not finished)
    """
    header, records_list, _ = read(path)
    ga = GEGA.from_settings(header["settings"])
    records = _Records(ga, header["repeats"], records_list)
    pruning = records.pruning_off is None
    while not ga.done:
        candidates = ga.ask()
        missing = False
        for c in candidates:
            known = records.fitness_for(c, ga.genome(c), _stop_at(ga, c, pruning))
            if known is None:
                missing = True
            else:
                ga.tell(c.index, known["fitness"], pruned=bool(known.get("pruned")))
        if missing:
            break
    return _result(ga, records)


def _worker_init() -> None:
    # one thread per worker process, set before any numerical library starts its thread pool
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = "1"


def _timed_run(run_fn: Callable[..., Any], genome: dict[str, float], seed: int, stop_at: float | None) -> tuple[Any, float]:
    start = time.perf_counter()
    result = run_fn(genome, seed) if stop_at is None else run_fn(genome, seed, stop_at=stop_at)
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
    prune: bool = True,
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

    With a prunable fitness and ``prune``, each child's runs get its ``stop_at`` and may stop once
    the child cannot be accepted; the population, every decision, the statistics and the best are
    those of the same study without pruning (docs/gega.md, "Pruning"). If a run raises
    :class:`~gega.PruningError`, pruning is turned off for good (recorded in the checkpoint) and
    the study is replayed without it, re-running only what a pruned record cannot answer.

    :param ga: the genetic algorithm (a new one: the driver replays the checkpoint into it)
    :param fitness: ``fitness(genome) -> value``, or a :class:`~gega.FitnessByApproximation`
    :param workers: with no ``executor``: 1 runs in this process, N > 1 in a pool of N processes
    :param executor: any ``concurrent.futures.Executor`` (e.g. Dask's ``Client.get_executor()``)
    :param checkpoint: the checkpoint file (None: no checkpoint)
    :param resume: continue the run recorded in ``checkpoint`` without re-running what finished
    :param prune: stop the runs of children that can no longer be accepted, when the fitness is
        prunable (``FitnessByApproximation(..., prunable=True)``); ignored otherwise. Not part of the
        checkpoint's settings: a study may be resumed with the other choice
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
    records = _Records(ga, fit.repeats, log.records if log else [])
    pruning = prune and fit.prunable and records.pruning_off is None

    own_pool = executor is None and workers > 1
    if executor is None:
        executor = _make_pool(workers) if own_pool else _InlineExecutor()
    bar = _progress(ga, verbose)
    try:
        while not ga.done:
            to_run = []
            for c in ga.ask():
                stop_at = _stop_at(ga, c, pruning)
                known = records.fitness_for(c, ga.genome(c), stop_at)
                if known is not None:
                    ga.tell(c.index, known["fitness"], pruned=bool(known.get("pruned")))
                else:
                    to_run.append((c, stop_at))
            if to_run:
                executor, invalid = _evaluate(ga, fit, to_run, executor, own_pool, workers, records, log)
                if invalid is not None:
                    # a pruned decision may be wrong: replay the whole study without pruning
                    pruning = False
                    _write(dict(type="pruning_off", reason=invalid), records, log)
                    ga.reset()
                    if bar is not None:
                        bar.reset()
                    continue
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
    return _result(ga, records)


def _make_pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init)


def _write(record: dict[str, Any], records: _Records, log: Checkpoint | None) -> None:
    if log:
        log.write(record)
    records.add(record)


def _error_text(error: BaseException) -> str:
    return "".join(traceback.format_exception_only(error)).strip()


def _evaluate(
    ga: GEGA,
    fit: FitnessByApproximation,
    requests: list[tuple[Candidate, float | None]],
    executor: Executor,
    own_pool: bool,
    workers: int,
    records: _Records,
    log: Checkpoint | None,
) -> tuple[Executor, str | None]:
    """
    Run the requests' missing runs, record each as it finishes, tell the GA each candidate whose
    runs are all in. Returns the executor to go on with, and why pruning is not exact if a run or a
    combine found out (then nothing more is told: the study is to be replayed without pruning).
    """
    invalid: list[str] = []

    def tell_if_complete(c: Candidate, stop_at: float | None) -> None:
        """Once all runs of a candidate are recorded: combine them, record the fitness, tell the GA."""
        genome = ga.genome(c)
        own = [records.run_for(c, r, genome, stop_at) for r in range(fit.repeats)]
        if invalid or any(r is None for r in own):
            return
        value, error, pruned = ga.worst_fitness, None, False
        if not any(r["error"] for r in own):  # type: ignore[index]
            results = [Pruned(r["result"]) if r.get("pruned") else r["result"] for r in own]  # type: ignore[union-attr,index]
            pruned = any(isinstance(r, Pruned) for r in results)
            try:
                value = float(fit.combine(results))
            except PruningError as failure:
                if stop_at is None:  # no bound was used: an error like any other
                    value, error, pruned = ga.worst_fitness, "combine: " + _error_text(failure), False
                else:
                    invalid.append(f"candidate {c.index}: {failure}")
                    return
            except Exception as failure:  # a combine that fails is a failed evaluation, recorded as such
                value, error, pruned = ga.worst_fitness, "combine: " + _error_text(failure), False
            if pruned and (math.isnan(value) or not ga._settles(value, stop_at)):
                invalid.append(f"candidate {c.index}: combine gave the bound {value!r}, not settled by stop_at={stop_at!r}")
                return
        _write(
            dict(type="fitness", candidate=c.index, genome=genome, stop_at=stop_at, fitness=value, pruned=pruned, error=error),
            records,
            log,
        )
        ga.tell(c.index, value, pruned=pruned)

    def record(
        c: Candidate, stop_at: float | None, repeat: int, seed: int, result: Any, error: str | None, wall_time: float | None
    ) -> None:
        pruned = isinstance(result, Pruned)
        entry = dict(
            type="run",
            candidate=c.index,
            repeat=repeat,
            seed=seed,
            genome=ga.genome(c),
            stop_at=stop_at,
            pruned=pruned,
            result=result.result if pruned else result,
            error=error,
            wall_time=wall_time,
        )
        _write(entry, records, log)
        tell_if_complete(c, stop_at)

    tasks = []
    for c, stop_at in requests:
        genome = ga.genome(c)
        missing = [r for r in range(fit.repeats) if records.run_for(c, r, genome, stop_at) is None]
        tasks += [(c, stop_at, r, run_seed(ga.seed, c.index, r)) for r in missing]
        if not missing:  # every run was recorded before a kill, the fitness line was not
            tell_if_complete(c, stop_at)

    def submit(c: Candidate, stop_at: float | None, seed: int) -> Future:
        try:
            return executor.submit(_timed_run, fit.run, ga.genome(c), seed, stop_at)
        except BrokenProcessPool as error:
            future: Future = Future()
            future.set_exception(error)
            return future

    def collect(future: Future, c: Candidate, stop_at: float | None, repeat: int, seed: int, retry_lost: bool) -> bool:
        """Record a finished task; False if its worker died (then it is recorded only if not ``retry_lost``)."""
        try:
            result, wall_time = future.result()
        except BrokenProcessPool:
            if not retry_lost:
                record(c, stop_at, repeat, seed, None, "the worker process died", None)
            return False
        except PruningError as error:
            if stop_at is None:  # no bound was used: an error like any other
                record(c, stop_at, repeat, seed, None, _error_text(error), None)
            else:  # not recorded: the run is made again, whole, once pruning is off
                invalid.append(f"candidate {c.index}, run {repeat}: {error}")
        except Exception as error:  # recorded; the genome gets the worst fitness
            record(c, stop_at, repeat, seed, None, _error_text(error), None)
        else:
            record(c, stop_at, repeat, seed, result, None, wall_time)
        return True

    futures = {submit(c, stop_at, seed): (c, stop_at, r, seed) for c, stop_at, r, seed in tasks}
    lost = []
    pending = set(futures)
    while pending:
        finished, pending = wait(pending, return_when="FIRST_COMPLETED")
        for future in sorted(finished, key=lambda f: (futures[f][0].index, futures[f][2])):
            if not collect(future, *futures[future], retry_lost=own_pool):
                lost.append(futures[future])
    # A dead worker breaks the whole pool, and every task it held fails with it: retry those one
    # at a time in a new pool, so that only the task that kills its worker is recorded as failed.
    broken = bool(lost)
    for c, stop_at, repeat, seed in lost:
        if broken:
            executor.shutdown(cancel_futures=True)
            executor = _make_pool(workers)
        broken = not collect(submit(c, stop_at, seed), c, stop_at, repeat, seed, retry_lost=False)
    if broken:
        executor.shutdown(cancel_futures=True)
        executor = _make_pool(workers)
    return executor, invalid[0] if invalid else None
