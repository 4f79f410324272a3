"""The driver: runs a :class:`~gega.core.GEGA` with an executor, a checkpoint and a progress bar."""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import pickle
import re
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

from gega.checkpoint import Checkpoint, read
from gega.checks import check_flag, check_integer, check_real, is_real
from gega.core import GEGA, Candidate
from gega.fitness import FitnessByApproximation, Pruned, PruningError, as_fitness, check_fitness, run_seed
from gega.peers import Peers, peers_key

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
                not record.get("pruned") or self.ga.bound_settles(record["fitness"], stop_at)
            ):
                return record
        return None

    def run_for(
        self, candidate: Candidate, repeat: int, genome: dict[str, float], stop_at: float | None
    ) -> dict[str, Any] | None:
        """
        The latest run record that answers this request, if any: a pruned run proved its ``stop_at``,
        on its own or with its peers' partial results, which the peers' final results extend.
        """
        for record in reversed(self.runs.get((candidate.index, repeat), [])):
            if self._same_genome(record, genome) and (
                not record.get("pruned") or self.ga.bound_settles(record["stop_at"], stop_at)
            ):
                return record
        return None

    def final_runs(self, candidate: Candidate, genome: dict[str, float]) -> list[dict[str, Any]]:
        """The latest run of each repeat for this genome, in repeat order (a repeat not recorded is left out)."""
        latest = []
        for repeat in range(self.repeats):
            same = [r for r in self.runs.get((candidate.index, repeat), []) if self._same_genome(r, genome)]
            if same:
                latest.append(same[-1])
        return latest

    def combine_error(self, candidate: Candidate, genome: dict[str, float]) -> str | None:
        same = [r for r in self.fitness.get(candidate.index, []) if self._same_genome(r, genome)]
        return same[-1].get("error") if same else None  # the first checkpoints had no error in fitness lines


def _stop_at(ga: GEGA, candidate: Candidate, pruning: bool) -> float | None:
    """
    The ``stop_at`` to evaluate a candidate with: None without pruning. With pruning every run gets
    one, the worst fitness where it may not stop (the initial population; a pruned genome whose true
    fitness is asked for), so that every run of the study checks the assumption its bound rests on.
    """
    if not pruning:
        return None
    return ga.worst_fitness if candidate.pruned or candidate.stop_at is None else candidate.stop_at


def _tell_recorded(ga: GEGA, records: _Records, pruning: bool) -> list[tuple[Candidate, float | None]]:
    """
    Ask the GA for its next candidates and tell it those whose fitness a record answers.

    :param ga: the GA
    :param records: the records to answer from
    :param pruning: whether the candidates' runs get a ``stop_at`` (:func:`_stop_at`)
    :return: the candidates no record answers, each with the ``stop_at`` to evaluate it with
    """
    requests = []
    for c in ga.ask():
        stop_at = _stop_at(ga, c, pruning)
        known = records.fitness_for(c, ga.genome(c), stop_at)
        if known is None:
            requests.append((c, stop_at))
        else:
            ga.tell(c.index, known["fitness"], pruned=bool(known.get("pruned")))
    return requests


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
    :raises ValueError: for a file that is not a checkpoint, or whose header cannot be read (see
        :func:`gega.checkpoint.read`, which also warns of each other line it skips)
    """
    header, records_list, _ = read(path)
    try:
        ga = GEGA.from_settings(header["settings"])
    except (TypeError, ValueError, KeyError) as error:
        raise ValueError(f"{path}, line 1: the header's settings make no GEGA: {_error_text(error)}") from None
    records = _Records(ga, header["repeats"], records_list)
    pruning = records.pruning_off is None
    while not ga.done:
        if _tell_recorded(ga, records, pruning):
            break  # the checkpoint ends before these candidates' fitness
    return _result(ga, records)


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
    share_bounds: bool = True,
    bounds_folder: str | Path | None = None,
    timeout: float | None = None,
    verbose: int = 1,
    metadata: dict[str, Any] | None = None,
) -> Result:
    """
    Run the GA to its end.

    Every run of every candidate is a task for the executor; results are written to the checkpoint
    as they finish, and told to the GA once all runs of a candidate are in. A run that raises, whose
    worker dies, that runs past ``timeout``, or whose fitness is not a finite real number, is
    recorded with its error and its genome gets the worst fitness. A dead worker breaks the
    driver's own pool and every task the pool held: those run again one at a time in a new pool, so
    that only the task whose worker dies is recorded as failed.

    With a prunable fitness and ``prune``, each child's runs get its ``stop_at`` and may stop once
    the child cannot be accepted; the population, every decision, the statistics and the best are
    those of the same study without pruning (docs/gega.md, "Pruning"). If a run raises
    :class:`~gega.PruningError`, pruning is turned off for good (recorded in the checkpoint) and
    the study is replayed without it, re-running only what a pruned record cannot answer. When the
    fitness shares its bounds, the runs of a candidate bound it together (``share_bounds``): more
    runs stop, sooner, and the decisions are still those of the unpruned study; only the bounds
    recorded for pruned genomes then depend on how the runs were scheduled.

    On an interrupt (Ctrl-C: ``KeyboardInterrupt``) or any other exception, the driver's own worker
    processes are terminated at once, the runs in flight are cancelled (not recorded: a resume runs
    them again), nothing more is written to the checkpoint, and the exception is raised again.

    :param ga: the genetic algorithm (a new one: the driver replays the checkpoint into it)
    :param fitness: ``fitness(genome) -> value``, or a :class:`~gega.FitnessByApproximation`
    :param workers: with no ``executor``, the number of worker processes the runs go to (spawned:
        the fitness must be picklable). With ``workers=1`` a fitness that cannot go to a process
        (a lambda, a local function, one defined in the script or session being run) runs in this
        process instead, where a crash of it ends the study. With an ``executor`` and a ``timeout``:
        the number of runs the executor runs at once
    :param executor: any ``concurrent.futures.Executor`` (e.g. Dask's ``Client.get_executor()``)
    :param checkpoint: the checkpoint file (None: no checkpoint)
    :param resume: continue the run recorded in ``checkpoint`` without re-running what finished
    :param prune: stop the runs of children that can no longer be accepted, when the fitness is
        prunable (``FitnessByApproximation(..., prunable=True)``); ignored otherwise. Not part of the
        checkpoint's settings: a study may be resumed with the other choice
    :param share_bounds: with pruning and a fitness that shares its bounds
        (``FitnessByApproximation(..., shares_bounds=True)``), let the runs of a candidate stop on
        their partial results together (:class:`~gega.Peers`); False: each run on its own. Not part
        of the checkpoint's settings
    :param bounds_folder: where the runs share their partial results: a folder every worker sees
        (a shared file system for a Dask cluster of several machines), in which the study makes
        and at its end removes a temporary folder. None: the temporary folder of this machine,
        which local worker processes (and a Dask cluster on this machine) see
    :param timeout: seconds a run may take (None: no limit), counted from when it is handed to a
        worker: with a timeout, at most ``workers`` runs are handed out at a time. A run past it is
        recorded as failed; in the driver's own pool its worker is killed and the pool replaced (the
        other runs it held run again), with an ``executor`` its future is cancelled (see
        docs/gega.md, "Failures"). Not part of the checkpoint's settings
    :param verbose: 0 silent, 1 a progress bar over generations with the current best
    :param metadata: what else defines the study (e.g. the fitness's env and budget), JSON-serialisable:
        written to the checkpoint's header, and on resume checked like the GA's settings
    :return: the result
    """
    if ga.candidates:
        raise ValueError("run() needs a GA that has not started (ga.candidates is not empty)")
    workers = check_integer("workers", workers, 1)
    if timeout is not None:
        allowed = "a number of seconds > 0, or None for no limit"
        timeout = check_real("timeout", timeout, allowed, finite=True)  # numpy's as Python's, for the messages
        if not timeout > 0:
            raise ValueError(f"timeout must be {allowed}, got {timeout!r}")
    # a flag read by its truth value would take "no" for yes
    resume = check_flag("resume", resume)
    prune = check_flag("prune", prune)
    share_bounds = check_flag("share_bounds", share_bounds)
    if resume and checkpoint is None:
        raise ValueError("resume=True needs a checkpoint path")
    try:
        json.dumps(metadata)
    except (TypeError, ValueError) as error:
        raise ValueError(f"metadata must be JSON-serialisable (numbers, strings, lists, dicts): {error}") from None
    fit = as_fitness(fitness)
    in_process = executor is None and _runs_in_process(fit, workers, timeout)
    header = dict(settings=ga.settings(), repeats=fit.repeats, metadata=metadata)
    log = Checkpoint(checkpoint, header, resume) if checkpoint else None
    records = _Records(ga, fit.repeats, log.records if log else [])
    pruning = prune and fit.prunable and records.pruning_off is None
    shared = None
    if pruning and fit.shares_bounds and share_bounds:
        if bounds_folder is not None:
            Path(bounds_folder).mkdir(parents=True, exist_ok=True)
        shared = tempfile.mkdtemp(prefix="gega-bounds-", dir=bounds_folder)

    bar = _progress(ga, verbose)
    try:
        with _WorkerPool(workers, executor, in_process=in_process) as pool:
            evaluator = _Evaluator(ga, fit, records, log, pool, timeout, shared)
            while not ga.done:
                invalid = evaluator.evaluate(_tell_recorded(ga, records, pruning))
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
        if log:
            log.close()
        if shared is not None:
            shutil.rmtree(shared, ignore_errors=True)
    return _result(ga, records)


# a script whose code runs only when it is the main module, not when a spawned worker imports it
_MAIN_GUARD = re.compile(r"""__name__\s*==\s*['"]__main__['"]|['"]__main__['"]\s*==\s*__name__""")


def _runs_in_process(fit: FitnessByApproximation, workers: int, timeout: float | None) -> bool:
    """
    Whether the runs go to this process rather than to spawned worker processes: only with one
    worker and no timeout (which only a worker process can enforce), and then only when a worker
    process could not run the fitness, or would run the script's study again.

    :raises ValueError: when worker processes are needed and cannot run the fitness
    """
    main = sys.modules.get("__main__")
    name = getattr(getattr(main, "__spec__", None), "name", None)
    # multiprocessing imports the main script again in each worker it spawns, to find what was
    # defined there: not a package's __main__.py, nor an interactive session, which it leaves alone
    script = None if name is not None and name.rpartition(".")[2] == "__main__" else getattr(main, "__file__", None)
    try:
        pickled = pickle.dumps(fit.run)
    except Exception as error:
        pickled = b""
        why = f"it cannot be pickled ({_error_text(error)}): define it at the top level of a module"
    else:
        why = None
        if script is not None and not _guarded(script):
            why = f'each worker would run {script} again as it starts: put its code under `if __name__ == "__main__":`'
        elif script is None and b"__main__" in pickled:
            why = "it is defined in __main__, which a worker process does not import: define it in a module"
    if workers == 1 and timeout is None:
        # a fitness defined in the script runs in this process too, as it always did: a worker
        # finds only what the script defines outside its `if __name__ == "__main__":` block
        return why is not None or b"__main__" in pickled
    if why is not None:
        needs = f"workers={workers}" + (" with a timeout" if timeout is not None else "")
        raise ValueError(f"{needs} runs the fitness in worker processes, but {why}")
    return False


def _guarded(script: str) -> bool:
    """Whether the script's code runs only when it is the main module (True too if it cannot be read: a frozen program)."""
    try:
        return bool(_MAIN_GUARD.search(Path(script).read_text(encoding="utf-8")))
    except (OSError, UnicodeError):
        return True


def _write(record: dict[str, Any], records: _Records, log: Checkpoint | None) -> None:
    if log:
        log.write(record)
    records.add(record)


# ---- the worker pool ----------------------------------------------------------------------------


def _worker_init() -> None:
    # one thread per worker process, set before any numerical library starts its thread pool
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = "1"
    # Ctrl-C in a terminal signals the whole process group: the driver stops its workers itself, and
    # a worker that died of it first would break the pool and print a traceback per process
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _make_pool(workers: int) -> ProcessPoolExecutor:
    """A new pool of ``workers`` one-thread processes (spawned, not forked: forking a process that runs threads is unsafe)."""
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init)


def _stop(pool: ProcessPoolExecutor) -> None:
    """
    Stop a process pool now: its processes are terminated (killed if they outlast a second), not
    waited for, and what they held is lost; ``shutdown`` would wait for the runs in progress.
    """
    processes = list((pool._processes or {}).values())  # no public handle on them before Python 3.14
    manager = pool._executor_manager_thread  # taken before shutdown, which forgets it
    for process in processes:
        process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + 1.0
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():  # a fitness that handles SIGTERM and goes on
            process.kill()
            process.join()
    # the pool's manager thread notices the dead processes and joins them itself: until it has, a process it
    # reaped can still read as alive here (its exit status is the manager's to record); it then closes its
    # wake-up pipe, which until Python 3.12 the interpreter's exit can write to while it closes (an OSError
    # printed at exit), so let it finish now
    if manager is not None:
        manager.join(5.0)


class _InlineExecutor(Executor):
    """Runs each task in this process when it is submitted (``workers=1`` with a fitness that cannot go to a process)."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as error:
            if isinstance(error, KeyboardInterrupt):
                raise
            future.set_exception(error)
        return future


class _WorkerPool:
    """
    Where the runs go, as a context manager: the executor given, or else the driver's own, a pool
    of ``workers`` processes, or this process. A dead worker breaks a process pool for good, and
    killing its processes is the only way to stop a run in it: :meth:`replace` starts a new one.
    The driver's own process pool is shut down on leaving the ``with`` block, its processes
    terminated at once when the block is left by an exception (Ctrl-C); an executor given is left
    running.

    :param workers: with no ``executor``: the number of worker processes
    :param executor: any ``concurrent.futures.Executor`` to submit to instead
    :param in_process: with one worker and no ``executor``, run in this process instead of in a
        worker process
    """

    def __init__(self, workers: int, executor: Executor | None = None, *, in_process: bool = True) -> None:
        self.workers = workers
        #: whether the pool is the driver's own process pool, the tasks of which may be run again in a new one
        self.owned = executor is None and not (workers == 1 and in_process)
        if executor is None:
            executor = _make_pool(workers) if self.owned else _InlineExecutor()
        self._executor = executor

    def __enter__(self) -> _WorkerPool:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc_info: object) -> None:
        if exc_type is None:
            self.shutdown()
        elif self.owned:  # interrupted or failed: the runs in progress are not waited for
            _stop(self._executor)  # type: ignore[arg-type]

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """
        Submit ``fn(*args)``. A broken pool's refusal comes back as a failed future, like the tasks
        the pool held when it broke, so that the caller handles both in one place.

        :param fn: the task (picklable for a process pool)
        :param args: its arguments
        :return: the task's future
        """
        try:
            return self._executor.submit(fn, *args)
        except BrokenProcessPool as error:
            future: Future = Future()
            future.set_exception(error)
            return future

    def replace(self) -> None:
        """Stop the current process pool, its processes and what they hold, and go on in a new one."""
        _stop(self._executor)  # type: ignore[arg-type]
        self._executor = _make_pool(self.workers)

    def shutdown(self) -> None:
        """Shut the driver's own process pool down, cancelling what it still holds."""
        if self.owned:
            self._executor.shutdown(cancel_futures=True)


# ---- evaluating candidates ----------------------------------------------------------------------


class _Task(NamedTuple):
    """One run of a candidate."""

    candidate: Candidate
    stop_at: float | None
    repeat: int
    seed: int


def _timed_run(
    run_fn: Callable[..., Any], genome: dict[str, float], seed: int, stop_at: float | None, peers: Peers | None = None
) -> tuple[Any, float]:
    start = time.perf_counter()
    if stop_at is None:
        result = run_fn(genome, seed)
    elif peers is None:
        result = run_fn(genome, seed, stop_at=stop_at)
    else:
        result = run_fn(genome, seed, stop_at=stop_at, peers=peers)
    return result, time.perf_counter() - start


def _error_text(error: BaseException) -> str:
    return "".join(traceback.format_exception_only(error)).strip()


def _order(task: _Task) -> tuple[int, int]:
    return task.candidate.index, task.repeat


class _Evaluator:
    """
    Evaluates the candidates no record answers: runs their missing runs in the pool, records each
    run as it finishes and each candidate's fitness once its runs are all in, and tells the GA.

    :param ga: the GA the candidates come from
    :param fit: the fitness
    :param records: the records so far, to which every new record is added
    :param log: the checkpoint every new record is written to (None: no checkpoint)
    :param pool: where the runs go
    :param timeout: seconds a run may take from when it is handed to a worker (None: no limit)
    :param shared: the folder where the runs of a candidate share their partial results (None: no sharing)
    """

    def __init__(
        self,
        ga: GEGA,
        fit: FitnessByApproximation,
        records: _Records,
        log: Checkpoint | None,
        pool: _WorkerPool,
        timeout: float | None = None,
        shared: str | None = None,
    ) -> None:
        self.ga = ga
        self.fit = fit
        self.records = records
        self.log = log
        self.pool = pool
        self.timeout = timeout
        self.shared = shared
        self._invalid: list[str] = []  # why pruning is not exact, as found out by the current evaluate()

    def evaluate(self, requests: list[tuple[Candidate, float | None]]) -> str | None:
        """
        Run the requests' missing runs, record each as it finishes, tell the GA each candidate whose
        runs are all in.

        :param requests: the candidates, each with the ``stop_at`` its runs get
        :return: why pruning is not exact if a run or a combine found out (then nothing more is told:
            the study is to be replayed without pruning), else None
        """
        self._invalid = []
        lost = self._run(self._missing_runs(requests), retry_lost=self.pool.owned)
        # A dead worker breaks the whole pool, and every task it held fails with it: retry those one
        # at a time in a new pool, so that only the task that kills its worker is recorded as failed.
        if lost:
            self.pool.replace()
        for task in lost:
            if self._run([task], retry_lost=False):
                self.pool.replace()
        return self._invalid[0] if self._invalid else None

    def _missing_runs(self, requests: list[tuple[Candidate, float | None]]) -> list[_Task]:
        """The runs no record answers; a candidate with none missing is told right away."""
        tasks = []
        for c, stop_at in requests:
            genome = self.ga.genome(c)
            known = [self.records.run_for(c, r, genome, stop_at) for r in range(self.fit.repeats)]
            missing = [r for r, record in enumerate(known) if record is None]
            tasks += [_Task(c, stop_at, r, run_seed(self.ga.seed, c.index, r)) for r in missing]
            if missing and self.shared is not None and stop_at is not None:
                # the runs recorded before (a resume) are the missing runs' peers too
                for r, record in enumerate(known):
                    if record is not None and not record["error"]:
                        self._peers(c, r).publish(record["result"])
            if not missing:  # every run was recorded before a kill, the fitness line was not
                self._tell_if_complete(c, stop_at)
        return tasks

    def _run(self, tasks: list[_Task], retry_lost: bool) -> list[_Task]:
        """
        Run the tasks in parallel, recording each as it finishes (those that finish together in a
        fixed order): all at once, or with a timeout ``workers`` at a time, so that a run's time
        counts from when it is handed to a worker.

        :param tasks: the runs
        :param retry_lost: leave a run whose worker died unrecorded, to be run again
        :return: the runs whose worker died
        """
        waiting = deque(tasks)
        running: dict[Future, tuple[_Task, float]] = {}  # each with when it was handed out
        at_once = len(tasks) if self.timeout is None else self.pool.workers
        lost = []
        try:
            while waiting or running:
                while waiting and len(running) < at_once:
                    task = waiting.popleft()
                    running[self._submit(task)] = (task, time.monotonic())
                finished, _ = wait(running, timeout=self._time_left(running), return_when=FIRST_COMPLETED)
                for future in sorted(finished, key=lambda f: _order(running[f][0])):
                    task, _ = running.pop(future)
                    if not self._collect(future, task, retry_lost):
                        lost.append(task)
                if self._overdue(running):
                    lost += self._stop_overdue(running, waiting, retry_lost)
        except BaseException:
            # interrupted (Ctrl-C) or failed: what an executor given still holds is not to run on
            for future in running:
                future.cancel()
            raise
        return lost

    def _time_left(self, running: dict[Future, tuple[_Task, float]]) -> float | None:
        """Seconds until the first of the running tasks is overdue (None: no timeout)."""
        if self.timeout is None:
            return None
        return max(0.0, min(started for _, started in running.values()) + self.timeout - time.monotonic())

    def _overdue(self, running: dict[Future, tuple[_Task, float]]) -> list[Future]:
        if self.timeout is None:
            return []
        now = time.monotonic()
        return [f for f, (_, started) in running.items() if not f.done() and now - started >= self.timeout]

    def _stop_overdue(
        self, running: dict[Future, tuple[_Task, float]], waiting: deque[_Task], retry_lost: bool
    ) -> list[_Task]:
        """
        Record the running tasks past the timeout as failed, and stop them: a process pool's by
        replacing the pool, whose other tasks then go back to the front of ``waiting``, to run again
        (those that finished meanwhile are recorded); an executor's by cancelling their futures, which
        does not stop a call already running (Dask runs it to its end and drops its result).

        :return: the tasks of the pool whose worker had died meanwhile
        """
        overdue = sorted(self._overdue(running), key=lambda f: _order(running[f][0]))
        now = time.monotonic()
        stopped = [(running.pop(f), f) for f in overdue]
        lost = []
        if self.pool.owned:
            done = sorted((f for f in running if f.done()), key=lambda f: _order(running[f][0]))
            for future in done:
                task, _ = running.pop(future)
                if not self._collect(future, task, retry_lost):
                    lost.append(task)
            waiting.extendleft(sorted((task for task, _ in running.values()), key=_order, reverse=True))
            running.clear()
            self.pool.replace()
        for (task, started), future in stopped:
            future.cancel()
            self._record(
                task, error=f"timed out: the run took longer than timeout={self.timeout!r} s", wall_time=now - started
            )
        return lost

    def _peers(self, c: Candidate, repeat: int) -> Peers:
        return Peers(self.shared, peers_key(c.index, self.ga.genome(c)), repeat, self.fit.repeats)  # type: ignore[arg-type]

    def _submit(self, task: _Task) -> Future:
        peers = None if self.shared is None or task.stop_at is None else self._peers(task.candidate, task.repeat)
        return self.pool.submit(_timed_run, self.fit.run, self.ga.genome(task.candidate), task.seed, task.stop_at, peers)

    def _collect(self, future: Future, task: _Task, retry_lost: bool) -> bool:
        """Record a finished task; False if its worker died (then it is recorded only if not ``retry_lost``)."""
        try:
            result, wall_time = future.result()
        except BrokenProcessPool:
            if not retry_lost:
                self._record(task, error="the worker process died")
            return False
        except PruningError as error:
            if task.stop_at is None:  # no bound was used: an error like any other
                self._record(task, error=_error_text(error))
            else:  # not recorded: the run is made again, whole, once pruning is off
                self._invalid.append(f"candidate {task.candidate.index}, run {task.repeat}: {error}")
        except Exception as error:  # recorded; the genome gets the worst fitness
            self._record(task, error=_error_text(error))
        else:
            self._record(task, result, wall_time=wall_time)
        return True

    def _record(self, task: _Task, result: Any = None, error: str | None = None, wall_time: float | None = None) -> None:
        pruned = isinstance(result, Pruned)
        entry = dict(
            type="run",
            candidate=task.candidate.index,
            repeat=task.repeat,
            seed=task.seed,
            genome=self.ga.genome(task.candidate),
            stop_at=task.stop_at,
            pruned=pruned,
            result=result.result if pruned else result,
            error=error,
            wall_time=wall_time,
        )
        _write(entry, self.records, self.log)
        self._tell_if_complete(task.candidate, task.stop_at)

    def _tell_if_complete(self, c: Candidate, stop_at: float | None) -> None:
        """Once all runs of a candidate are recorded: combine them, record the fitness, tell the GA."""
        genome = self.ga.genome(c)
        own = [self.records.run_for(c, r, genome, stop_at) for r in range(self.fit.repeats)]
        if self._invalid or any(r is None for r in own):
            return
        fitness = self._combine(c, stop_at, own)  # type: ignore[arg-type]
        if fitness is None:
            return
        value, error, pruned = fitness
        _write(
            dict(type="fitness", candidate=c.index, genome=genome, stop_at=stop_at, fitness=value, pruned=pruned, error=error),
            self.records,
            self.log,
        )
        self.ga.tell(c.index, value, pruned=pruned)

    def _combine(
        self, c: Candidate, stop_at: float | None, runs: list[dict[str, Any]]
    ) -> tuple[float, str | None, bool] | None:
        """
        The candidate's fitness from the records of its runs, with its error and whether it is a
        bound; None if pruning turned out not to be exact (noted in ``_invalid``).
        """
        if any(r["error"] for r in runs):
            return self.ga.worst_fitness, None, False
        results = [Pruned(r["result"]) if r.get("pruned") else r["result"] for r in runs]
        pruned = any(isinstance(r, Pruned) for r in results)
        try:
            combined = self.fit.combine(results)
        except Exception as failure:
            if isinstance(failure, PruningError) and stop_at is not None:
                self._invalid.append(f"candidate {c.index}: {failure}")
                return None
            # a combine that fails is a failed evaluation, recorded as such (a PruningError too when no bound was used)
            return self.ga.worst_fitness, "combine: " + _error_text(failure), False
        if pruned and not (is_real(combined) and not math.isnan(combined) and self.ga.bound_settles(float(combined), stop_at)):
            self._invalid.append(
                f"candidate {c.index}: combine gave the bound {combined!r}, not settled by stop_at={stop_at!r}"
            )
            return None
        try:
            return check_fitness(combined), None, pruned
        except (TypeError, ValueError) as failure:  # no finite real number: a failed evaluation too
            return self.ga.worst_fitness, "combine: " + _error_text(failure), False
