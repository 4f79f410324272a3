"""The evaluator: runs the candidates' runs in the pool, records each, combines them into a fitness, tells the GA."""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, NamedTuple

from gega.checkpoint import Checkpoint
from gega.checks import is_real
from gega.core import GEGA, Candidate
from gega.fitness import FitnessByApproximation, Pruned, PruningError, check_fitness, run_seed
from gega.peers import Peers, peers_key
from gega.pool import _WorkerPool
from gega.results import _error_text, _Records, _write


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
