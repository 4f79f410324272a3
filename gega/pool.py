"""Where a study's runs go: the driver's own pool of worker processes, this process, or an executor given."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any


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
