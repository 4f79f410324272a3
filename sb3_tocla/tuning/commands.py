"""
What the package's three commands (``sb3-tocla-tune``, ``sb3-tocla-experiments`` and
``python -m sb3_tocla.zoo.comparison``) share: argument types that refuse a bad value by saying
what is allowed, and stopping at once on Ctrl-C.

On Ctrl-C a command stops every process it started, records nothing that was cut short, prints one
line saying how to go on and exits with :data:`EXIT_INTERRUPTED`; on SIGTERM (:func:`stop_signals`)
it does the same and exits with :data:`EXIT_TERMINATED`. The processes it starts are kept
out of reach of the terminal's Ctrl-C (a worker ignores it, a child process runs in its own session),
so that the command alone decides how each one stops: one that is cut short must not record itself
as done (the Zoo's ``train`` saves its model and exits with status 0 on a Ctrl-C of its own).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future, InvalidStateError, ProcessPoolExecutor
from pathlib import Path
from typing import Any

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "ChildProcesses",
    "StoppableExecutor",
    "Terminated",
    "dask_executor",
    "directory",
    "env_id",
    "finite_float",
    "ignore_sigint",
    "interrupted",
    "json_object",
    "non_negative_int",
    "positive_int",
    "stop_signals",
    "terminate_pool",
]

#: the exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)
EXIT_INTERRUPTED = 128 + signal.SIGINT
#: the exit status of a command stopped by SIGTERM (128 + SIGTERM)
EXIT_TERMINATED = 128 + signal.SIGTERM


# ---- argument types: each refuses a bad value with what is allowed (argparse adds the option's name)


def _integer(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < low:
        raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    return _integer(text, 1)


def non_negative_int(text: str) -> int:
    """An argparse type: an integer >= 0."""
    return _integer(text, 0)


def finite_float(text: str) -> float:
    """An argparse type: a finite number (not nan or inf)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def json_object(text: str) -> dict[str, Any]:
    """An argparse type: a JSON object, as a dict."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}, which is not valid JSON ({error})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object ({{...}}), got {text!r}")
    return value


def directory(text: str) -> Path:
    """An argparse type: the path of a folder, which may not exist yet, but is not a file."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"must be a folder (existing or new), got {text!r}, which is a file")
    return path


def env_id(text: str) -> str:
    """
    An argparse type: the id of a registered gymnasium environment (``module:Id`` imports the
    module first, as ``gymnasium.make`` does).
    """
    import gymnasium as gym

    module, _, name = text.rpartition(":")
    try:
        if module:
            importlib.import_module(module)
        gym.spec(name)
    except (ImportError, gym.error.Error) as error:
        raise argparse.ArgumentTypeError(f"must be a registered gymnasium environment id, got {text!r}: {error}") from None
    return text


# ---- Ctrl-C -------------------------------------------------------------------------------------


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised (by :func:`stop_signals`) where Ctrl-C raises KeyboardInterrupt: a command stops the same way."""


def interrupted(prog: str, how_to_go_on: str, error: BaseException | None = None) -> int:
    """
    Say, in one line, that a command was stopped by Ctrl-C (or SIGTERM) and how to go on.

    :param prog: the command's name
    :param how_to_go_on: e.g. "run the same command again to go on"
    :param error: the KeyboardInterrupt that stopped it; a :class:`Terminated` says "terminated"
    :return: :data:`EXIT_INTERRUPTED`, or :data:`EXIT_TERMINATED` after SIGTERM, for the command to exit with
    """
    terminated = isinstance(error, Terminated)
    print(f"{prog}: {'terminated' if terminated else 'interrupted'}: {how_to_go_on}", file=sys.stderr)
    return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated


@contextlib.contextmanager
def stop_signals(drain: threading.Event | None = None) -> Iterator[None]:
    """
    In a command's main thread, for the block's time: SIGTERM (``kill``, a batch scheduler's stop)
    stops the command as Ctrl-C does, by raising :class:`Terminated` there; with ``drain``, SIGUSR1
    sets it, which the command reads as "let what runs finish, start nothing more". The handlers
    before the block are put back after it; in any other thread nothing changes (Python handles
    signals in the main thread alone).

    :param drain: the event SIGUSR1 sets (None: SIGUSR1 keeps its handler)
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, _raise_terminated)}
    if drain is not None:
        previous[signal.SIGUSR1] = signal.signal(signal.SIGUSR1, lambda signum, frame: drain.set())
    try:
        yield
    finally:
        for signum, handler in previous.items():
            # None: a handler not installed from Python, which cannot be put back from here
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)


def dask_executor(address: str | None, parser: argparse.ArgumentParser) -> tuple[Executor | None, Any]:
    """
    The executor of the Dask cluster at ``address`` (a command's ``--dask-scheduler``), with its client.

    :param address: the scheduler's address; None: no cluster
    :param parser: the command's parser, whose error() names the option when distributed is missing
        or the scheduler cannot be reached
    :return: ``(client.get_executor(), client)``, or ``(None, None)`` without an address
    """
    if address is None:
        return None, None
    try:
        from distributed import Client
    except ImportError:
        parser.error("--dask-scheduler needs Dask's distributed package: pip install 'sb3-tocla[dask]'")
    try:
        client = Client(address)
    except (OSError, ValueError, TypeError) as error:  # no scheduler there, or no address
        parser.error(f"argument --dask-scheduler: cannot connect to {address!r}: {error}")
    return client.get_executor(), client


def ignore_sigint() -> None:
    """
    The initializer of a worker process: ignore Ctrl-C, which the command handles by stopping the
    worker itself, and let SIGTERM end it (a forked worker would inherit :func:`stop_signals`' handler).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def terminate_pool(pool: ProcessPoolExecutor) -> None:
    """
    Stop a process pool at once: kill its workers, drop the tasks it holds, and do not wait for them.

    :param pool: the pool, which the caller created
    """
    # before Python 3.14 (terminate_workers) a ProcessPoolExecutor has no public way to stop its running tasks
    workers = list((pool._processes or {}).values())
    # taken before shutdown(wait=False), which sets it to None
    manager = pool._executor_manager_thread
    for worker in workers:
        worker.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    for worker in workers:
        worker.join()
    # as gega's pool stop does: wait for the manager thread, which fails the running tasks' futures
    # (BrokenProcessPool) once it sees their workers dead and closes its wake-up pipe before the
    # interpreter exits (before Python 3.12 it can write to the pipe while it closes)
    if manager is not None:
        manager.join(5.0)


class StoppableExecutor(Executor):
    """
    An executor the caller does not own (a Dask cluster's) as seen by :func:`gega.run` calls in other
    threads, which a Ctrl-C does not reach: :meth:`stop` fails every task not yet done, and every
    later one, with :class:`KeyboardInterrupt`, so that each of those calls stops as it does on
    Ctrl-C, and cancels the tasks in the executor.

    :param executor: the executor the tasks go to
    """

    def __init__(self, executor: Executor) -> None:
        self._executor = executor
        self._lock = threading.Lock()
        self._pending: dict[Future, Future] = {}  # our future -> the executor's
        self._stopped = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        """Submit ``fn(*args, **kwargs)`` to the executor; after :meth:`stop`, a future failed with KeyboardInterrupt."""
        ours: Future = Future()
        with self._lock:
            if self._stopped:
                ours.set_exception(KeyboardInterrupt())
                return ours
            theirs = self._executor.submit(fn, *args, **kwargs)
            self._pending[ours] = theirs
        ours.add_done_callback(lambda done: theirs.cancel() if done.cancelled() else None)  # the caller's cancel
        theirs.add_done_callback(lambda done: self._settle(ours, done))
        return ours

    def _settle(self, ours: Future, theirs: Future) -> None:
        with self._lock:
            if self._pending.pop(ours, None) is None:
                return  # stop() has failed it already
        # the caller may have cancelled ours meanwhile
        with contextlib.suppress(InvalidStateError):
            if theirs.cancelled():
                ours.set_exception(KeyboardInterrupt())
            elif theirs.exception() is not None:
                ours.set_exception(theirs.exception())
            else:
                ours.set_result(theirs.result())

    def stop(self) -> None:
        """Fail every task not yet done, and every later one, with KeyboardInterrupt; cancel them in the executor."""
        with self._lock:
            self._stopped = True
            pending, self._pending = self._pending, {}
        for ours, theirs in pending.items():
            theirs.cancel()
            with contextlib.suppress(InvalidStateError):  # the caller may have cancelled ours meanwhile
                ours.set_exception(KeyboardInterrupt())


class ChildProcesses:
    """
    The child processes of a command, each in a session of its own (out of reach of the terminal's
    Ctrl-C, and a process group with whatever it starts), stopped together by :meth:`stop`.
    :meth:`run` may be called from several threads at once.

    :param closed: once it is set, no more processes start (those running go on to their end)
    """

    def __init__(self, closed: threading.Event | None = None) -> None:
        self._lock = threading.Lock()
        self._running: set[subprocess.Popen] = set()
        self._closed = closed
        self.stopped = False

    @property
    def closed(self) -> bool:
        """Whether no more processes start: :meth:`stop` was called, or ``closed`` is set."""
        return self.stopped or (self._closed is not None and self._closed.is_set())

    def run(self, command: Sequence[str], input: bytes | None = None, **popen_kwargs: Any) -> int | None:
        """
        Run a command to its end (nothing, once :meth:`stop` was called or ``closed`` set).

        :param command: the command
        :param input: bytes to write to its standard input (None: it inherits this process's)
        :param popen_kwargs: more arguments of ``subprocess.Popen`` (``stdout``, ``env``, ...)
        :return: its exit status; None if :meth:`stop` ended it, or it came after :meth:`stop` or ``closed``
        """
        with self._lock:  # a process is started and registered, or not at all, never behind stop()'s back
            if self.closed:
                return None
            stdin = subprocess.PIPE if input is not None else None
            process = subprocess.Popen(command, stdin=stdin, start_new_session=True, **popen_kwargs)
            self._running.add(process)
        try:
            process.communicate(input)
        finally:
            with self._lock:
                self._running.discard(process)
        return None if self.stopped else process.returncode

    def stop(self, first: signal.Signals = signal.SIGKILL, grace: float = 0.0) -> None:
        """
        Start no more processes; send ``first`` to those running and, after at most ``grace`` seconds,
        kill what is left of their sessions (their own children included).

        :param first: the signal that asks a process to stop
        :param grace: the seconds a process has to stop after ``first``
        """
        with self._lock:
            self.stopped = True
            running = list(self._running)
        for process in running:
            _signal_group(process, first)
        deadline = time.monotonic() + grace
        for process in running:
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(max(0.0, deadline - time.monotonic()))
            _signal_group(process, signal.SIGKILL)


def _signal_group(process: subprocess.Popen, signum: signal.Signals) -> None:
    # the child leads its session's process group, whose id is its pid, as long as any member lives
    with contextlib.suppress(ProcessLookupError, PermissionError):  # every member of it is gone
        os.killpg(process.pid, signum)
