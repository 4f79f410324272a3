"""
The comparison's queue: every run is one ``python -m sb3_tocla.zoo train`` process of the RL
Baselines3 Zoo, ``workers`` at a time on this machine or each a task of a Dask cluster, and is
finished once its ``run.json`` exists, which is written (atomically) when its process has ended
with status 0; a run that fails leaves ``<algo>.error.txt`` and the others go on. The folders are
those of :mod:`sb3_tocla.zoo.layout`; the command line around the queue is
:mod:`sb3_tocla.zoo.comparison`.

One runner at a time on a folder: the runner holds ``comparison.lock`` (an flock, which the system
releases when its process ends, killed or not) while its runs go, on this machine or on a Dask
cluster, and a second runner on the folder is refused with the process that holds it. A run whose
process outlived its runner (a Dask worker's after a Ctrl-C, the Zoo's process of a runner killed
with SIGKILL) holds its log: the next runner leaves that run to it rather than take it for stale.
A ``run.json`` that cannot be read (cut short, garbage) is set aside as
``<algo>.run.json.broken-<time>``, with a warning, and its run runs again.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ThreadPoolExecutor, wait
from pathlib import Path
from typing import IO, Any, NamedTuple

from sb3_tocla.tuning.commands import ChildProcesses
from sb3_tocla.version import __version__
from sb3_tocla.zoo import ALGORITHMS, hyperparams_file
from sb3_tocla.zoo.layout import (
    PAPER_VARIANTS,
    SETTINGS,
    read_monitor,
    read_record,
    read_settings,
    run_folder,
    set_aside,
    setting,
    write_atomic,
    zoo_algo,
    zoo_log,
)

__all__ = ["Job", "hyperparams_path", "run_all", "run_jobs"]

_PAPER_HYPERPARAMS = Path(__file__).parent / "hyperparams" / "paper"

#: the Zoo's own hyper-parameters of SB3's algorithms for the tasks it has none for under their names (v5 MuJoCo)
_SB3_HYPERPARAMS = Path(__file__).parent / "hyperparams" / "sb3"


def hyperparams_path(algo: str, env: str | None = None) -> Path:
    """
    The hyper-parameter file the Zoo's train reads for an algorithm on an env: ours, the paper's
    settings, or for SB3's algorithms the Zoo's own (ours of ``hyperparams/sb3/`` where it has the
    env: the Zoo's v4 entries as v5).

    :param algo: the Zoo name of the algorithm (a name of :data:`~sb3_tocla.zoo.layout.ALGOS`)
    :param env: the environment id (None: the Zoo's own file of SB3's algorithm)
    :return: the YAML file's path
    """
    if algo in ALGORITHMS:
        return hyperparams_file(algo)
    if algo in PAPER_VARIANTS:
        return _PAPER_HYPERPARAMS / f"{zoo_algo(algo)}.yml"
    ours = _SB3_HYPERPARAMS / f"{algo}.yml"
    if env is not None and ours.exists():
        import yaml

        if env in (yaml.safe_load(ours.read_text()) or {}):
            return ours
    import rl_zoo3

    return Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"


def _command(settings: dict[str, Any], algo: str, seed: int, output: Path) -> list[str]:
    own = algo in PAPER_VARIANTS or hyperparams_path(algo, settings["env"]).parent == _SB3_HYPERPARAMS
    conf = ["--conf-file", str(hyperparams_path(algo, settings["env"]))] if own else []
    hyperparams = list(settings.get("hyperparams") or [])
    if settings.get("seconds"):
        # a wall-clock budget: the run ends at the steps or the seconds, whichever comes first
        stop = {"sb3_tocla.zoo.callbacks.StopTrainingAfter": {"seconds": settings["seconds"], "verbose": 1}}
        hyperparams.append(f"callback:[{stop!r}]")
    return [
        sys.executable,
        "-m",
        "sb3_tocla.zoo",
        "train",
        "--algo",
        zoo_algo(algo),
        *conf,
        "--env",
        settings["env"],
        "--seed",
        str(seed),
        "-n",
        str(settings["steps"]),
        "-f",
        str(run_folder(output, seed, algo).parent),
        "--eval-freq",
        str(settings["eval_freq"]),
        "--eval-episodes",
        str(settings["eval_episodes"]),
        "--num-threads",
        "1",
        *(["--hyperparams", *hyperparams] if hyperparams else []),
    ]


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[IO[str] | None]:
    # the file, open and locked for the block; None when another process holds its lock. A lock of flock(2) is the
    # open file's: a process that dies releases it (a killed runner leaves none behind), and a child process that
    # inherited the file holds it as long as it lives
    with open(path, "a+") as stream:  # not "w": the holder's content is read for the refusal
        try:
            fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            if error.errno not in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES):
                raise SystemExit(
                    f"cannot lock {path} ({error.strerror}): the comparison needs a file system with file locks (flock) "
                    "for its folder, so that two runners do not delete each other's runs"
                ) from None
            yield None
        else:
            yield stream


@contextlib.contextmanager
def _runner_lock(outputs: Iterable[Path]) -> Iterator[None]:
    # one runner at a time on a comparison's folder: a second one would take the first's runs in progress for stale
    # ones and delete them. Held by the runner's process, also while the runs go on a Dask cluster's workers
    with contextlib.ExitStack() as held:
        for output in outputs:
            output.mkdir(parents=True, exist_ok=True)
            path = output / "comparison.lock"
            stream = held.enter_context(_locked(path))
            if stream is None:
                holder = path.read_text().strip() or "a runner that is starting"
                raise SystemExit(
                    f"{output} is in use by another runner of the comparison, {holder}: let it end (kill -USR1 "
                    "stops it after its runs in progress) or choose another --output; a runner killed holds it no more"
                )
            # emptied before the lock goes, so that a stale holder is never named
            held.callback(stream.truncate, 0)
            stream.truncate(0)
            stream.write(f"process {os.getpid()} on {socket.gethostname()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
            stream.flush()
        yield


class _RunInProgress(Exception):
    # a run another process has in hand: its log's lock is held
    pass


# the packages a run's result or speed depends on, recorded in its run.json (the Zoo process runs in this Python)
_PACKAGES = ("stable_baselines3", "sb3_contrib", "rl_zoo3", "gymnasium", "mujoco", "box2d", "torch", "numpy", "numba")


def _versions() -> dict[str, str | None]:
    # each package's installed version, None where it is not installed
    from importlib import metadata

    versions: dict[str, str | None] = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _machine() -> dict[str, Any]:
    # the CPU's model name (Linux's /proc/cpuinfo, else what platform tells) and count: wall times differ by machine
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as info:
            cpu = next((line.split(":", 1)[1].strip() for line in info if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"cpu": cpu, "cpu_count": os.cpu_count()}


def _run_one(
    settings: dict[str, Any], algo: str, seed: int, output: Path, children: ChildProcesses
) -> tuple[bool | None, float]:
    # one Zoo training run in its own process; a stale folder of an unfinished run is removed first.
    # None: stopped (children.stop()) or not started (children closed), nothing recorded; _RunInProgress: another
    # process has it in hand
    if children.closed:
        return None, 0.0
    folder = run_folder(output, seed, algo)
    log = folder.parent / f"{algo}.log"
    error = folder.parent / f"{algo}.error.txt"
    folder.parent.mkdir(parents=True, exist_ok=True)
    # the log is the run's lock, held by its Zoo process too (whose output it is): a run whose process outlived its
    # runner (a runner killed with SIGKILL, a Dask worker's run after the command's Ctrl-C) is not taken for stale
    with _locked(log) as stream:
        if stream is None:
            raise _RunInProgress(f"its log {log} is held by a process that runs it (fuser {log} names it)")
        stream.truncate(0)
        if folder.exists():
            shutil.rmtree(folder)
        command = _command(settings, algo, seed, output)
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
        start = time.perf_counter()
        returncode = children.run(command, stdout=stream, stderr=subprocess.STDOUT, env=env)
        wall_time = time.perf_counter() - start
        if returncode is None:
            return None, wall_time
        # an earlier failure's record goes once the run has run (a run that fails again writes its own)
        error.unlink(missing_ok=True)
        if returncode != 0:
            tail = log.read_text().splitlines()[-40:]
            error.write_text(f"exit status {returncode}: {' '.join(command)}\n" + "\n".join(tail) + "\n")
            return False, wall_time
        # the steps it ran: the budget, or with a wall-clock budget those of its finished episodes
        steps = _episode_steps(folder, settings["env"]) if settings.get("seconds") else settings["steps"]
        record = {
            "algo": algo,
            "seed": seed,
            **settings,
            "wall_time_s": wall_time,
            "steps_run": steps,
            "steps_per_s": steps / wall_time,
            "command": command[1:],
            "sb3_tocla": __version__,
            "python": sys.version.split()[0],
            "versions": _versions(),
            "machine": _machine(),
        }
        write_atomic(folder / "run.json", json.dumps(record, indent=2) + "\n")
    return True, wall_time


def _episode_steps(folder: Path, env: str) -> int:
    # the steps of a run's finished episodes, from its Monitor files
    return int(sum(read_monitor(path)[1].sum() for path in zoo_log(folder, env).glob("*.monitor.csv")))


def _check_settings(output: Path, settings: dict[str, Any]) -> None:
    # in a folder the runner holds (made by _runner_lock)
    recorded = read_settings(output)
    if recorded is not None:
        different = [key for key in SETTINGS if setting(recorded, key) != setting(settings, key)]
        if different:
            listed = ", ".join(f"{key}={setting(recorded, key)!r} (asked {setting(settings, key)!r})" for key in different)
            raise SystemExit(f"{output} holds a comparison with other settings: {listed}; choose another --output")
    else:
        write_atomic(output / "comparison.json", json.dumps(settings, indent=2) + "\n")


def _check_dependencies(envs: Iterable[str]) -> None:
    # each task can be made here: a task whose simulator is not installed (MuJoCo, Box2D) would fail every one of
    # its runs, each after its process's start; other errors are left to the runs (the Zoo registers tasks of its own)
    import gymnasium as gym

    for env in envs:
        try:
            gym.make(env).close()
        except gym.error.DependencyNotInstalled as error:
            raise SystemExit(
                f"{env} cannot be made on this machine ({error}); no run started. "
                "pip install 'sb3-tocla[benchmark]' installs MuJoCo and Box2D, the suite's simulators"
            ) from None
        except Exception:
            pass


class Job(NamedTuple):
    """One training run of a comparison: an algorithm, a seed, and the comparison's folder and settings."""

    output: Path
    settings: dict[str, Any]
    algo: str
    seed: int


def run_all(
    output: Path,
    algos: Sequence[str],
    seeds: Sequence[int],
    settings: dict[str, Any],
    workers: int = 1,
    verbose: int = 1,
    executor: Executor | None = None,
    drain: threading.Event | None = None,
) -> int:
    """
    Train every (algorithm, seed) pair not yet finished, seed by seed, ``workers`` at a time.

    On Ctrl-C (KeyboardInterrupt) the runs' processes are killed at once, no run starts, nothing is
    recorded of the runs cut short, and the KeyboardInterrupt is raised again.

    :param output: the comparison's folder
    :param algos: the Zoo names of the algorithms
    :param seeds: the seeds
    :param settings: ``env``, ``steps``, ``eval_freq`` and ``eval_episodes``, shared by every run; optional
        ``hyperparams`` (the Zoo's ``--hyperparams`` entries) and ``seconds`` (a wall-clock budget: a run ends at
        the steps or the seconds, whichever comes first)
    :param workers: runs at a time, >= 1
    :param verbose: 0 silent, 1 one line per finished run
    :param executor: run on it instead (a Dask cluster's, as :func:`run_jobs`)
    :param drain: once it is set, no run starts (as :func:`run_jobs`)
    :return: the number of runs that failed
    """
    jobs = [Job(output, settings, algo, seed) for seed in seeds for algo in algos]
    return run_jobs(jobs, workers, verbose, executor, drain)


def _run_detached(settings: dict[str, Any], algo: str, seed: int, output: Path) -> tuple[bool | None, float]:
    # a run on a Dask worker: its Zoo process is the worker's child, out of reach of the command's Ctrl-C
    return _run_one(settings, algo, seed, output, ChildProcesses())


def run_jobs(
    jobs: Sequence[Job],
    workers: int = 1,
    verbose: int = 1,
    executor: Executor | None = None,
    drain: threading.Event | None = None,
) -> int:
    """
    Train every job not yet finished, in the order given, ``workers`` at a time: the runs of one
    comparison or of several (the suite's tasks), each comparison's settings checked against its folder.
    This process holds each folder's ``comparison.lock`` until it returns, so that a second runner on
    one of them is refused (``SystemExit``, naming the folder and the process that holds it). A run
    whose ``run.json`` cannot be read is not finished: the file is set aside, with a warning, and the
    run runs again. A run whose log another process holds (its run goes on there) is left to it, with
    a warning.

    On Ctrl-C (KeyboardInterrupt) the runs' processes are killed at once, no run starts, nothing is
    recorded of the runs cut short, and the KeyboardInterrupt is raised again.

    With an ``executor`` (a Dask cluster's ``Client.get_executor()``) each run is a task of its own,
    whose Zoo process the worker starts, as many at a time as the cluster runs; the output folder
    must then be on a file system the workers share. Ctrl-C cancels the runs not started; those
    running go on to their end on the cluster and are recorded if they finish. Without one, a task
    whose simulator is not installed here (``gymnasium.error.DependencyNotInstalled``) ends the
    command (``SystemExit``) before any run starts.

    :param jobs: the runs
    :param workers: runs at a time, >= 1 (without an executor)
    :param verbose: 0 silent, 1 one line per finished run
    :param executor: where the runs go (None: ``workers`` processes on this machine)
    :param drain: once it is set (the command's SIGUSR1), no run starts and those running go on to
        their end and are recorded, then this returns; on a Dask cluster, whose queued runs cannot be
        told from its running ones, every run not finished is cancelled, and those running go on and
        are recorded if they finish, as on Ctrl-C
    :return: the number of runs that failed
    """
    settings_of = {job.output: job.settings for job in jobs}
    with _runner_lock(settings_of):
        for output, settings in settings_of.items():
            _check_settings(output, settings)
        todo = [job for job in jobs if not _finished(job)]
        if verbose and len(todo) < len(jobs):
            print(f"{len(jobs) - len(todo)} runs already finished: skipped")
        if executor is None:
            _check_dependencies(dict.fromkeys(job.settings["env"] for job in todo))
        return _run_todo(todo, workers, verbose, executor, drain)


def _finished(job: Job) -> bool:
    # whether the run has its record; one that cannot be read is set aside, and the run runs again
    folder = run_folder(job.output, job.seed, job.algo)
    path = folder / "run.json"
    if not path.exists():
        return False
    try:
        read_record(path)
    except ValueError as error:
        aside = set_aside(path, folder.parent / f"{job.algo}.run.json")
        warnings.warn(f"{error}: the run is not finished and runs again; the broken file is kept as {aside}", stacklevel=2)
        return False
    return True


def _run_todo(
    todo: Sequence[Job], workers: int, verbose: int, executor: Executor | None, drain: threading.Event | None
) -> int:
    # the runs, in the folders the runner holds (run_jobs)
    failed = done = 0
    children = ChildProcesses(closed=drain)  # a set drain starts no Zoo process, race-free
    futures: dict[Future, Job] = {}
    with ThreadPoolExecutor(max_workers=workers) as pool:
        try:
            if executor is None:
                futures = {pool.submit(_run_one, *_arguments(job), children): job for job in todo}
            else:
                futures = {executor.submit(_run_detached, *_arguments(job)): job for job in todo}
            pending, draining = set(futures), False
            while pending:
                # with a drain, look at it twice a second (a signal handler cannot wake this wait)
                finished, pending = wait(pending, timeout=None if drain is None else 0.5, return_when=FIRST_COMPLETED)
                if drain is not None and drain.is_set() and not draining:
                    draining = True
                    cancelled = {future for future in pending if future.cancel()}
                    pending -= cancelled
                    if verbose:
                        print(
                            f"stopping after the runs in progress: {len(cancelled)} will not start, "
                            f"{len(pending)} go on to their end",
                            flush=True,
                        )
                for future in finished:
                    if future.cancelled():
                        continue
                    job = futures[future]
                    run = f"{job.settings['env']} {job.algo} seed {job.seed}"
                    try:
                        ok, wall_time = future.result()
                    except _RunInProgress as busy:
                        warnings.warn(f"{run}: left to the process that runs it, {busy}", stacklevel=2)
                        continue
                    if ok is None:  # not started: the drain came first
                        continue
                    failed += not ok
                    done += 1
                    if verbose:
                        where = run_folder(job.output, job.seed, job.algo)
                        status = "done" if ok else f"FAILED (see {where.parent / (job.algo + '.error.txt')})"
                        print(f"[{done}/{len(todo)}] {run}: {status} in {wall_time:.0f} s", flush=True)
        except BaseException:
            # Ctrl-C (which reaches this thread alone) or an error: no run starts, those running here are killed
            pool.shutdown(wait=False, cancel_futures=True)
            children.stop()
            if executor is not None:
                for future in futures:
                    future.cancel()
            raise
    return failed


def _arguments(job: Job) -> tuple[dict[str, Any], str, int, Path]:
    return job.settings, job.algo, job.seed, job.output
