"""
AC, CACLA, FAC, TOCLA and StreamAC against SB3's SAC, TD3, PPO and A2C, each trained by the RL
Baselines3 Zoo with its hyper-parameter file (the Zoo's published ones for SB3's algorithms, ours for
ours), at one budget of environment steps and over the same seeds; ``ac_paper``, ``cacla_paper``,
``fac_paper`` and ``tocla_paper`` are the paper's four with the paper's settings
(``sb3_tocla/zoo/hyperparams/paper/``).

``--suite`` runs the continuous-control suite instead (:mod:`sb3_tocla.zoo.suite`, docs/benchmark.md):
every task with its own budget and evaluation schedule, one comparison folder per task
(``<output>/<env>/``), the runs of every task and seed in one queue, seed by seed; with
``--wall-clock`` SB3's SAC and PPO on the suite's wall-clock tasks for the wall time of our runs
there (``<output>/<env>/wall-clock/<algo>/``, each run stopped at the budget or at those seconds).

``python -m sb3_tocla.zoo.comparison --output results/comparison`` runs every (algorithm, seed)
pair as its own ``python -m sb3_tocla.zoo train`` process, ``--workers`` at a time, then writes the
report: ``comparison.md`` (the table), ``comparison.png`` (the curves) and ``summary.json``.
Finished runs are skipped, so the same command resumes after a stop; ``--report-only`` only
reports. A run is finished when its ``run.json`` exists, which is written (atomically) once its
process has ended with status 0; a run that fails leaves ``<algo>.error.txt`` and the others go on.
Ctrl-C kills every run's process at once (their sessions are their own: the Zoo would save a model
cut short and end with status 0 on a Ctrl-C of its own), records nothing of the runs cut short
(their folders are removed when they run again) and exits with status 130; SIGTERM (``kill``, a
batch scheduler's stop) does the same and exits with status 143. SIGUSR1 (``kill -USR1 <pid>``)
stops the command gently: the runs in progress go on to their end and are recorded, no other starts,
the report is written and the command exits with status 0; the same command run again goes on. (On
a Dask cluster, whose queue cannot tell the runs in progress from those waiting, SIGUSR1 cancels
every run not finished, and those in progress go on on the cluster and are recorded when they end,
as after a Ctrl-C.)

One runner at a time on a folder: the runner holds ``comparison.lock`` (an flock, which the system
releases when its process ends, killed or not) while its runs go, on this machine or on a Dask
cluster, and a second runner on the folder is refused with the process that holds it. A run whose
process outlived its runner (a Dask worker's after a Ctrl-C, the Zoo's process of a runner killed
with SIGKILL) holds its log: the next runner leaves that run to it rather than take it for stale.
A ``run.json`` that cannot be read (cut short, garbage) is set aside as
``<algo>.run.json.broken-<time>``, with a warning, and its run runs again; a ``comparison.json`` that
cannot be read is rebuilt from the settings its finished runs record (or refused, naming the file,
where they record none or differ); the report leaves out, naming it, a run with a file it cannot read.

Layout of the output folder::

    comparison.json                          the settings every run shares (checked on resume)
    comparison.lock                          the runner's lock: its process id while it runs
    runs/seed_<s>/<algo>/<env>_1/            the Zoo's log folder: monitor files, evaluations.npz,
                                             the model and the hyper-parameters it used
    runs/seed_<s>/paper/<algo>/...           the same, of an algorithm with the paper's settings (<algo>_paper)
    runs/seed_<s>/<algo>/run.json            written when the run finished: the settings, the
                                             command, the package's version, the wall time, the
                                             steps it ran (with a wall-clock budget: those of its
                                             finished episodes) and steps/s, the versions of the
                                             packages it ran on (SB3, gymnasium, MuJoCo, torch...)
                                             and the machine's CPU
    runs/seed_<s>/<algo>.log                 the Zoo's output (and the run's lock)
    comparison.md, comparison.png, summary.json
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import fcntl
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
import warnings
import zipfile
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ThreadPoolExecutor, wait
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np

from sb3_tocla import registry
from sb3_tocla.tuning.commands import (
    ChildProcesses,
    dask_executor,
    directory,
    env_id,
    finite_float,
    interrupted,
    positive_int,
    stop_signals,
)
from sb3_tocla.version import __version__
from sb3_tocla.zoo import ALGORITHMS, hyperparams_file
from sb3_tocla.zoo import suite as suite_tasks
from sb3_tocla.zoo.curves import WINDOW, merge_episodes, return_at, solve_step, training_curve

__all__ = [
    "ALGOS",
    "PAPER_VARIANTS",
    "Job",
    "build_parser",
    "load_run",
    "main",
    "our_wall_time",
    "report",
    "run_all",
    "run_jobs",
    "wall_clock_folder",
]

#: the paper's four with the paper's settings, each trained by the Zoo as its algorithm with
#: ``sb3_tocla/zoo/hyperparams/paper/<algo>.yml``
PAPER_VARIANTS = tuple(f"{spec.zoo_name}_paper" for spec in registry.ALGORITHMS.values())

#: every algorithm of the comparison by its Zoo name, ours (:data:`sb3_tocla.zoo.ALGORITHMS`) first
ALGOS = (*ALGORITHMS, *PAPER_VARIANTS, "sac", "td3", "ppo", "a2c")
_SETTINGS = ("env", "steps", "eval_freq", "eval_episodes", "hyperparams", "seconds")
#: the value of a setting that a comparison.json written before it existed lacks
_UNSET = {"hyperparams": [], "seconds": None}
_PAPER_HYPERPARAMS = Path(__file__).parent / "hyperparams" / "paper"
#: the Zoo's own hyper-parameters of SB3's algorithms for the tasks it has none for under their names (v5 MuJoCo)
_SB3_HYPERPARAMS = Path(__file__).parent / "hyperparams" / "sb3"


def _zoo_algo(algo: str) -> str:
    # the name the Zoo's --algo takes
    return algo.removesuffix("_paper") if algo in PAPER_VARIANTS else algo


def _label(algo: str) -> str:
    # the name in tables and plots: our class names, SB3's algorithms in capitals
    name = ALGORITHMS[_zoo_algo(algo)].__name__ if _zoo_algo(algo) in ALGORITHMS else algo.upper()
    return f"{name} (paper)" if algo in PAPER_VARIANTS else name


def _run_folder(output: Path, seed: int, algo: str) -> Path:
    # where the Zoo's train (-f <its parent>) logs a run: <algo>/, or paper/<algo>/ for the paper's settings
    seed_folder = output / "runs" / f"seed_{seed}"
    return seed_folder / "paper" / _zoo_algo(algo) if algo in PAPER_VARIANTS else seed_folder / algo


def _zoo_log(run_folder: Path, env: str) -> Path:
    return run_folder / f"{env}_1"


def _command(settings: dict[str, Any], algo: str, seed: int, output: Path) -> list[str]:
    own = algo in PAPER_VARIANTS or _hyperparams_path(algo, settings["env"]).parent == _SB3_HYPERPARAMS
    conf = ["--conf-file", str(_hyperparams_path(algo, settings["env"]))] if own else []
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
        _zoo_algo(algo),
        *conf,
        "--env",
        settings["env"],
        "--seed",
        str(seed),
        "-n",
        str(settings["steps"]),
        "-f",
        str(_run_folder(output, seed, algo).parent),
        "--eval-freq",
        str(settings["eval_freq"]),
        "--eval-episodes",
        str(settings["eval_episodes"]),
        "--num-threads",
        "1",
        *(["--hyperparams", *hyperparams] if hyperparams else []),
    ]


def _write_atomic(path: Path, text: str) -> None:
    # a kill while writing leaves the old file or none, never half of one: run.json marks a run finished
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _read_record(path: Path, keys: Sequence[str] = ()) -> dict[str, Any]:
    # a JSON object the runner wrote (run.json, comparison.json); a ValueError naming the file where it is not one
    # (cut short by a full disk or a copy, garbage, another program's file) or lacks one of the keys
    try:
        record = json.loads(path.read_text())
    except ValueError as error:  # UnicodeDecodeError and JSONDecodeError alike
        raise ValueError(f"{path} cannot be read ({error})") from None
    if not isinstance(record, dict):
        raise ValueError(f"{path} is not a record of the comparison (not a JSON object)")
    missing = [key for key in keys if key not in record]
    if missing:
        raise ValueError(f"{path} is not a record of the comparison (no {', '.join(missing)})")
    return record


def _set_aside(path: Path, name: Path) -> Path:
    # a file that cannot be read is kept, not deleted (it may be all that is left of a run), under a name no reader looks at
    aside = name.with_name(f"{name.name}.broken-{time.strftime('%Y%m%d-%H%M%S')}")
    os.replace(path, aside)
    return aside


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
    folder = _run_folder(output, seed, algo)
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
        _write_atomic(folder / "run.json", json.dumps(record, indent=2) + "\n")
    return True, wall_time


def _episode_steps(run_folder: Path, env: str) -> int:
    # the steps of a run's finished episodes, from its Monitor files
    return int(sum(_read_monitor(path)[1].sum() for path in _zoo_log(run_folder, env).glob("*.monitor.csv")))


def _setting(settings: dict[str, Any], key: str) -> Any:
    # a setting's value, or the one a record written before the setting existed means
    return settings.get(key, _UNSET.get(key))


def _read_settings(output: Path) -> dict[str, Any] | None:
    # the settings of the comparison in a folder (None: there is none). A comparison.json that cannot be read is
    # rebuilt from the settings its finished runs record (each run.json holds them), the broken file set aside
    path = output / "comparison.json"
    if not path.exists():
        return None
    try:
        return _read_record(path)
    except ValueError as error:
        broken = str(error)
    recorded = []
    for record_path in sorted(output.glob("runs/seed_*/**/run.json")):
        with contextlib.suppress(ValueError):  # a run's broken record tells nothing
            record = _read_record(record_path, ("env", "steps"))
            recorded.append({key: record[key] for key in _SETTINGS if key in record})
    distinct = {json.dumps({key: _setting(r, key) for key in _SETTINGS}, sort_keys=True) for r in recorded}
    if len(distinct) != 1:
        why = "no finished run records its settings" if not distinct else "its finished runs record different settings"
        fix = "delete it to start the comparison afresh" if not distinct else "restore it from a copy"
        raise SystemExit(f"{broken}, and {why}: {fix}, or choose another --output")
    settings = recorded[0]
    aside = _set_aside(path, path)
    _write_atomic(path, json.dumps(settings, indent=2) + "\n")
    warnings.warn(
        f"{broken}: rebuilt from the settings its {len(recorded)} finished runs record; the broken file is kept as {aside}",
        stacklevel=2,
    )
    return settings


def _check_settings(output: Path, settings: dict[str, Any]) -> None:
    # in a folder the runner holds (made by _runner_lock)
    recorded = _read_settings(output)
    if recorded is not None:
        different = [key for key in _SETTINGS if _setting(recorded, key) != _setting(settings, key)]
        if different:
            listed = ", ".join(f"{key}={_setting(recorded, key)!r} (asked {_setting(settings, key)!r})" for key in different)
            raise SystemExit(f"{output} holds a comparison with other settings: {listed}; choose another --output")
    else:
        _write_atomic(output / "comparison.json", json.dumps(settings, indent=2) + "\n")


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
    folder = _run_folder(job.output, job.seed, job.algo)
    path = folder / "run.json"
    if not path.exists():
        return False
    try:
        _read_record(path)
    except ValueError as error:
        aside = _set_aside(path, folder.parent / f"{job.algo}.run.json")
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
                        where = _run_folder(job.output, job.seed, job.algo)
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


def _read_monitor(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # SB3's Monitor file: a JSON comment line, the header "r,l,t", then one line per finished episode
    try:
        lines = path.read_text().splitlines()
        if len(lines) < 2 or not lines[1].startswith("r,l,t"):
            raise ValueError("no 'r,l,t' header")
        rows = [line.split(",")[:3] for line in lines[2:] if line.strip()]
        table = np.array(rows, dtype=float).reshape(-1, 3)
    except ValueError as error:  # a header, a number or a character that is not one
        raise ValueError(f"{path} is not a Monitor file of SB3 ({error})") from None
    return table[:, 0], table[:, 1].astype(np.int64), table[:, 2]


def _read_evaluations(path: Path) -> tuple[np.ndarray, np.ndarray]:
    # the steps and the mean return of each evaluation, from the Zoo's evaluations.npz
    try:
        with np.load(path) as evaluations:
            steps, results = evaluations["timesteps"], evaluations["results"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as error:  # what a broken file raises
        raise ValueError(f"{path} cannot be read ({error})") from None
    return np.asarray(steps, dtype=np.int64), np.asarray(results, dtype=float).mean(axis=1)


def load_run(output: Path, seed: int, algo: str, env: str) -> dict[str, Any] | None:
    """
    One finished run's data: its training curve, its evaluations and its wall time.

    :param output: the comparison's folder
    :param seed: the seed
    :param algo: the Zoo name of the algorithm
    :param env: the environment id
    :return: ``curve`` (:class:`RunCurve`), ``eval_steps``, ``eval_returns`` (the mean return of
        each evaluation), ``wall_time_s``; None if the run has not finished, or if one of its files
        cannot be read (a warning names it)
    """
    folder = _run_folder(output, seed, algo)
    if not (folder / "run.json").exists():
        return None
    log = _zoo_log(folder, env)
    try:
        record = _read_record(folder / "run.json", ("wall_time_s",))
        episodes = [_read_monitor(monitor) for monitor in sorted(log.glob("*.monitor.csv"))]
        eval_steps, eval_returns = _read_evaluations(log / "evaluations.npz")
    except ValueError as error:
        warnings.warn(f"{error}: the run is left out of the report", stacklevel=2)
        return None
    return {
        "curve": merge_episodes(episodes),
        "eval_steps": eval_steps,
        "eval_returns": eval_returns,
        "wall_time_s": float(record["wall_time_s"]),
    }


def _eval_at(run: dict[str, Any], budget: int) -> float:
    # the last evaluation within the budget
    within = np.flatnonzero(run["eval_steps"] <= budget)
    return float(run["eval_returns"][within[-1]]) if within.size else float("nan")


def _mean_std(values: Sequence[float]) -> str:
    values = np.asarray(values, dtype=float)
    values = values[~np.isnan(values)]
    if values.size == 0:
        return "-"
    return f"{values.mean():.1f} ± {values.std():.1f}"


def report(output: Path, budgets: Sequence[int] | None = None, solved_return: float | None = None) -> dict[str, Any]:
    """
    The comparison's table, plot and summary, from the finished runs in ``output``. A run with a
    file that cannot be read is left out, with a warning that names the file; a ``comparison.json``
    that cannot be read is rebuilt from the settings the runs record.

    :param output: the comparison's folder
    :param budgets: the step budgets of the table's columns (default: 20,000 and the runs' steps)
    :param solved_return: the return that counts as solved (default: the environment's
        ``reward_threshold``; NaN: none, the table's solved columns are left empty)
    :return: the summary written to ``summary.json``
    :raises SystemExit: when ``output`` holds no comparison or no finished run that can be read
    """
    import gymnasium as gym

    settings = _read_settings(output)
    if settings is None:
        raise SystemExit(f"no comparison in {output}: run it first (without --report-only)")
    env, steps = settings["env"], int(settings["steps"])
    budgets = sorted({min(int(b), steps) for b in (budgets or (20_000, steps))})
    if solved_return is None:
        solved_return = gym.spec(env).reward_threshold
        if solved_return is None:
            raise SystemExit(f"{env} has no reward_threshold: give --solved-return")
    seed_folders = sorted((output / "runs").glob("seed_*"), key=lambda path: int(path.name.split("_")[1]))
    seeds = [int(path.name.split("_")[1]) for path in seed_folders]
    grid = np.linspace(steps / 50, steps, 50).astype(int)

    rows, summary = [], {"settings": settings, "budgets": budgets, "solved_return": solved_return, "algorithms": {}}
    curves: dict[str, np.ndarray] = {}
    for algo in ALGOS:
        runs = [run for seed in seeds if (run := load_run(output, seed, algo, env)) is not None]
        if not runs:
            continue
        solve = [None if math.isnan(solved_return) else solve_step(run["curve"], solved_return) for run in runs]
        solved = [s for s in solve if s is not None]
        wall = np.array([run["wall_time_s"] for run in runs])
        entry = {
            "seeds": len(runs),
            "training_return": {b: [return_at(run["curve"], b) for run in runs] for b in budgets},
            "eval_return": {b: [_eval_at(run, b) for run in runs] for b in budgets},
            "episodes": {b: [int(np.searchsorted(run["curve"].steps, b, side="right")) for run in runs] for b in budgets},
            "solve_steps": solve,
            "wall_time_s": wall.tolist(),
        }
        summary["algorithms"][algo] = entry
        curves[algo] = np.array([training_curve(run["curve"], grid) for run in runs])
        cells = [_label(algo), str(len(runs))]
        for b in budgets:
            cells += [_mean_std(entry["training_return"][b]), _mean_std(entry["eval_return"][b])]
        cells += [
            f"{np.median(entry['episodes'][budgets[-1]]):.0f}",
            "-" if math.isnan(solved_return) else f"{len(solved)} / {len(runs)}",
            f"{np.median(solved):,.0f}" if solved else "-",
            f"{np.median(wall):,.0f}",
        ]
        rows.append(cells)
    if not rows:
        raise SystemExit(f"no finished run in {output}")

    header = ["algorithm", "seeds"]
    for b in budgets:
        header += [f"training return at {b:,}", f"evaluation return at {b:,}"]
    header += [
        f"episodes in {budgets[-1]:,} steps (median)",
        f"solved (last {WINDOW} ≥ {solved_return:g})",
        "steps to solve (median)",
        "wall time per run (s, median)",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    (output / "comparison.md").write_text("\n".join(lines) + "\n")
    (output / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default) + "\n")
    _plot(output / "comparison.png", grid, curves, env, solved_return)
    return summary


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value)}")


def _plot(path: Path, grid: np.ndarray, curves: dict[str, np.ndarray], env: str, solved_return: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, axis = plt.subplots(figsize=(8, 5))
    for algo, runs in curves.items():
        with warnings.catch_warnings():  # NaN before a run's first episode ends
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(runs, axis=0)
            low, high = np.nanpercentile(runs, 25, axis=0), np.nanpercentile(runs, 75, axis=0)
        style = "-" if algo in ALGORITHMS else ":" if algo in PAPER_VARIANTS else "--"
        (line,) = axis.plot(grid, mean, style, label=f"{_label(algo)} ({len(runs)} seed{'s' if len(runs) != 1 else ''})")
        axis.fill_between(grid, low, high, color=line.get_color(), alpha=0.15)
    if not math.isnan(solved_return):
        axis.axhline(solved_return, color="grey", linewidth=0.8, linestyle=":")
    axis.set_xlabel("environment steps")
    axis.set_ylabel(f"training return (mean of the last {WINDOW} episodes)")
    axis.set_title(f"{env}: mean over seeds, interquartile range shaded")
    axis.legend(loc="lower right", fontsize="small")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def _hyperparams_path(algo: str, env: str | None = None) -> Path:
    # the hyper-parameter file the Zoo's train reads for an algorithm on an env: ours, the paper's settings, or
    # for SB3's algorithms the Zoo's own (ours of hyperparams/sb3/ where it has the env: the Zoo's v4 entries as v5)
    if algo in ALGORITHMS:
        return hyperparams_file(algo)
    if algo in PAPER_VARIANTS:
        return _PAPER_HYPERPARAMS / f"{_zoo_algo(algo)}.yml"
    ours = _SB3_HYPERPARAMS / f"{algo}.yml"
    if env is not None and ours.exists():
        import yaml

        if env in (yaml.safe_load(ours.read_text()) or {}):
            return ours
    import rl_zoo3

    return Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"


def _has_hyperparams(algo: str, env: str) -> bool:
    # as the Zoo's train looks them up: the env's own entry, the Atari entry for an Atari env, or a default
    import gymnasium as gym
    import yaml

    entries = yaml.safe_load(_hyperparams_path(algo, env).read_text()) or {}
    atari = "atari" in entries and "AtariEnv" in str(gym.spec(env).entry_point)
    return env in entries or "default" in entries or atari


def _hyperparameter(text: str) -> str:
    # one of the Zoo's --hyperparams entries, NAME:VALUE
    name, colon, value = text.partition(":")
    if not colon or not name.isidentifier() or not value:
        raise argparse.ArgumentTypeError(f"must be NAME:VALUE (as the Zoo's --hyperparams), got {text!r}")
    return text


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`main`."""
    parser = argparse.ArgumentParser(
        prog="python -m sb3_tocla.zoo.comparison",
        description="Our algorithms against SB3's, each trained by the RL Baselines3 Zoo at one budget of steps.",
        epilog="Ctrl-C stops every run at once (exit status 130; SIGTERM too, 143): the runs that finished are kept, those "
        "cut short are not, and the same command trains them again. SIGUSR1 (kill -USR1 PID) lets the runs in progress "
        "finish and starts no more.",
    )
    parser.add_argument("--output", type=directory, required=True, help="the comparison's folder (resumed if it exists)")
    parser.add_argument(
        "--algos",
        nargs="+",
        choices=ALGOS,
        help="the algorithms (Zoo names; default: all, with --suite ours with the recipe, "
        f"with --wall-clock {' '.join(suite_tasks.WALL_CLOCK_EVAL_FREQ)})",
    )
    parser.add_argument("--seeds", type=positive_int, default=10, help="seeds 0 .. N-1")
    parser.add_argument("--env", type=env_id, help="gymnasium environment id (default: MountainCarContinuous-v0)")
    parser.add_argument("--steps", type=positive_int, help="environment steps of every run (default: 50000)")
    parser.add_argument("--eval-freq", type=positive_int, help="steps between evaluations, <= --steps (default: 10000)")
    parser.add_argument("--eval-episodes", type=positive_int, help="episodes of each evaluation (default: 5)")
    parser.add_argument(
        "--suite",
        action="store_true",
        help="the continuous-control suite (docs/benchmark.md): every task with its own budget and evaluations, "
        "one folder per task in --output; not with --env, --steps, --eval-freq, --eval-episodes, --budgets, --solved-return",
    )
    parser.add_argument(
        "--envs", nargs="+", choices=list(suite_tasks.SUITE), metavar="ENV", help="with --suite: these of its tasks only"
    )
    parser.add_argument(
        "--no-long-runs",
        action="store_true",
        help="with --suite: every run ends at its task's budget ("
        + ", ".join(f"{env} not to {steps:,}" for env, steps in suite_tasks.LONG_RUNS.items())
        + ")",
    )
    parser.add_argument(
        "--wall-clock",
        action="store_true",
        help="with --suite: SB3's algorithms on "
        f"{' and '.join(suite_tasks.WALL_CLOCK_TASKS)} (those of --envs) for the wall time of our finished runs "
        "at the budget, in <output>/<env>/wall-clock/<algo>/ (the report's return-against-seconds curves)",
    )
    parser.add_argument(
        "--hyperparams",
        nargs="+",
        type=_hyperparameter,
        metavar="NAME:VALUE",
        help="override these entries of every run's hyper-parameters, as the Zoo's --hyperparams "
        "(e.g. bootstrap_time_limits:True env_wrapper:None); part of the comparison's settings",
    )
    parser.add_argument("--workers", type=positive_int, default=1, help="runs at a time (one process each)")
    parser.add_argument(
        "--dask-scheduler",
        metavar="ADDRESS",
        help="run on this Dask cluster instead of --workers (--output on a file system its workers share)",
    )
    parser.add_argument(
        "--budgets", type=positive_int, nargs="+", help="the table's step budgets, <= --steps (default: 20000 and --steps)"
    )
    parser.add_argument(
        "--solved-return", type=finite_float, help="the return that counts as solved (default: the env's threshold)"
    )
    parser.add_argument("--report-only", action="store_true", help="only write the report from the finished runs")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    The command line: ``python -m sb3_tocla.zoo.comparison --output DIR [options]``.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    :raises SystemExit: 130 on Ctrl-C; with a message when runs failed or there is nothing to report
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    args.drain = threading.Event()  # SIGUSR1: the runs in progress finish, no more start
    go_on = "run the same command again to go on"
    try:
        with stop_signals(args.drain):
            _compare(parser, args)
    except KeyboardInterrupt as error:  # Ctrl-C, or SIGTERM (Terminated)
        raise SystemExit(interrupted(parser.prog, f"the finished runs are kept in {args.output}; {go_on}", error)) from None
    if args.drain.is_set():
        if args.dask_scheduler:
            kept = "the runs in progress on the cluster go on there and are recorded when they end: let them end, then"
        else:
            kept = "the runs that finished are kept;"
        print(f"{parser.prog}: SIGUSR1: no run started after it; {kept} {go_on}", file=sys.stderr)


_DEFAULTS = {"env": "MountainCarContinuous-v0", "steps": 50_000, "eval_freq": 10_000, "eval_episodes": 5}


def _compare(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    import gymnasium as gym

    twice = sorted({a for a in args.algos or () if args.algos.count(a) > 1})
    if twice:
        parser.error(f"argument --algos: each algorithm once, got {', '.join(twice)} more than once")
    for name in ("wall_clock", "no_long_runs"):
        if getattr(args, name) and not args.suite:
            parser.error(f"argument --{name.replace('_', '-')}: only with --suite")
    if args.suite:
        _compare_suite(parser, args)
        return
    if args.envs:
        parser.error("argument --envs: only with --suite (give one task with --env)")
    args.algos = args.algos or list(ALGOS)
    for name, value in _DEFAULTS.items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    settings = {"env": args.env, "steps": args.steps, "eval_freq": args.eval_freq, "eval_episodes": args.eval_episodes}
    if args.hyperparams:
        settings["hyperparams"] = list(args.hyperparams)
    if args.report_only:
        settings = _read_settings(args.output)
        if settings is None:
            raise SystemExit(f"no comparison in {args.output}: run it first (without --report-only)")
    if args.solved_return is None and gym.spec(settings["env"]).reward_threshold is None:
        parser.error(f"argument --solved-return: is needed, since {settings['env']} has no reward_threshold")
    too_big = [b for b in args.budgets or () if b > settings["steps"]]
    if too_big:
        parser.error(f"argument --budgets: each must be <= the steps of every run ({settings['steps']}), got {too_big}")
    failed = 0
    if not args.report_only:
        if args.eval_freq > args.steps:
            parser.error(f"argument --eval-freq: must be <= --steps ({args.steps}), got {args.eval_freq}")
        missing = [a for a in args.algos if not _has_hyperparams(a, args.env)]
        if missing:
            parser.error(
                f"argument --env: no hyper-parameters for {args.env} of {', '.join(missing)} "
                f"(in {', '.join(str(_hyperparams_path(a, args.env)) for a in missing)})"
            )
        failed = _on_executor(
            parser,
            args,
            lambda executor: run_all(
                args.output,
                args.algos,
                range(args.seeds),
                settings,
                workers=args.workers,
                executor=executor,
                drain=args.drain,
            ),
        )
    report(args.output, args.budgets, args.solved_return)
    print(f"wrote {args.output / 'comparison.md'}, comparison.png and summary.json")
    if failed:
        raise SystemExit(f"{failed} runs failed: see the <algo>.error.txt files in {args.output / 'runs'}")


def _on_executor(parser: argparse.ArgumentParser, args: argparse.Namespace, work: Callable[[Executor | None], int]) -> int:
    # the runs on the Dask cluster of --dask-scheduler (its client closed after them), or on local processes (None)
    executor, client = dask_executor(args.dask_scheduler, parser)
    try:
        return work(executor)
    finally:
        if client is not None:
            client.close()


def _run_queue(parser: argparse.ArgumentParser, args: argparse.Namespace, jobs: Sequence[Job]) -> int:
    # the jobs, --workers at a time or on the cluster of --dask-scheduler, until done or drained (SIGUSR1)
    workers, drain = args.workers, args.drain
    return _on_executor(parser, args, lambda executor: run_jobs(jobs, workers=workers, executor=executor, drain=drain))


def _suite_settings(env: str, budget_only: bool = False) -> dict[str, Any]:
    # the comparison settings of a task of the suite: to its long run's steps, or with budget_only to its budget
    return {
        "env": env,
        "steps": suite_tasks.SUITE[env] if budget_only else suite_tasks.run_steps(env),
        "eval_freq": suite_tasks.eval_freq(env),
        "eval_episodes": suite_tasks.EVAL_EPISODES,
    }


def _solved_return(env: str) -> float:
    # the suite's solved return, else the env's threshold, else none (NaN)
    import gymnasium as gym

    threshold = suite_tasks.SOLVED.get(env, gym.spec(env).reward_threshold)
    return math.nan if threshold is None else float(threshold)


def _compare_suite(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    # every task of the suite (or of --envs), the runs of all of them in one queue, seed by seed
    given = [f"--{name.replace('_', '-')}" for name in (*_DEFAULTS, "budgets", "solved_return") if getattr(args, name)]
    if given:
        parser.error(f"argument --suite: not with {', '.join(given)}: the suite sets them for each task")
    envs = args.envs or list(suite_tasks.SUITE)
    if args.report_only and not any(
        (args.output / env / "comparison.json").exists() or any((args.output / env / "wall-clock").glob("*/comparison.json"))
        for env in envs
    ):
        raise SystemExit(f"no comparison in {args.output}: run it first (without --report-only)")
    if args.wall_clock:
        if args.no_long_runs:
            parser.error("argument --no-long-runs: not with --wall-clock (whose runs end at the budget or the seconds)")
        _compare_wall_clock(parser, args, envs)
        return
    args.algos = args.algos or list(ALGORITHMS)
    if not args.report_only:
        missing = [f"{env} of {a}" for env in envs for a in args.algos if not _has_hyperparams(a, env)]
        if missing:
            parser.error(f"argument --algos: no hyper-parameters for {', '.join(missing)}")
        overrides = {"hyperparams": list(args.hyperparams)} if args.hyperparams else {}
        jobs = [
            Job(args.output / env, {**_suite_settings(env, args.no_long_runs), **overrides}, algo, seed)
            for seed in range(args.seeds)
            for env in envs
            for algo in args.algos
        ]
        failed = _run_queue(parser, args, jobs)
    else:
        failed = 0
    for env in envs:
        folder = args.output / env
        settings = _read_settings(folder)
        if settings is None or not any(_readable(path) for path in folder.glob("runs/seed_*/**/run.json")):
            continue
        budget, steps = suite_tasks.SUITE[env], settings["steps"]
        budgets = sorted({budget // 10, budget // 2, budget, steps})
        report(folder, budgets, _solved_return(env))
        print(f"wrote {folder / 'comparison.md'}, comparison.png and summary.json")
    _suite_report(args.output, args.report_only)
    if failed:
        raise SystemExit(f"{failed} runs failed: see the <algo>.error.txt files in {args.output}/<env>/runs")


def _readable(path: Path) -> bool:
    # whether a run's record can be read (no warning: the report names those it cannot)
    try:
        _read_record(path)
    except ValueError:
        return False
    return True


def _suite_report(output: Path, required: bool = False) -> None:
    # the suite's report, if a run has finished; with required (--report-only), a refusal if none has
    if any(output.glob("*/runs/seed_*/**/run.json")):
        from sb3_tocla.zoo.suite_report import suite_report

        suite_report(output)
        print(f"wrote {output / 'benchmark.md'}, headline.md, curves.png, wall_clock.png, aggregates.png and summary.json")
    elif required:
        raise SystemExit(f"no finished run in {output}: run the suite first (without --report-only)")


def wall_clock_folder(output: Path, env: str, algo: str) -> Path:
    """
    The comparison folder of an SB3 algorithm's wall-clock runs on a task of the suite.

    :param output: the suite's folder
    :param env: the task
    :param algo: the Zoo name of SB3's algorithm
    :return: ``<output>/<env>/wall-clock/<algo>``
    """
    return output / env / "wall-clock" / algo


def our_wall_time(folder: Path, env: str, steps: int) -> float:
    """
    The wall time SB3's algorithms get on a task: of our algorithms with the recipe that have finished
    runs there, the longest median over seeds of the wall-clock seconds at ``steps`` (from their
    Monitor files, evaluations included, as the report's curves against seconds).

    :param folder: the task's comparison folder in the suite
    :param env: the task
    :param steps: the steps (the task's budget)
    :return: the seconds, rounded up
    :raises SystemExit: when none of ours has finished a run there
    """
    from sb3_tocla.zoo.suite_report import _runs, wall_time_at

    medians = []
    for algo in ALGORITHMS:
        seconds = [float(wall_time_at(np.array([steps]), r["monitor_steps"], r["monitor_times"])[0])
                   for r in _runs(folder, env, algo)]  # fmt: skip
        if seconds:
            medians.append(float(np.median(seconds)))
    if not medians:
        raise SystemExit(f"no finished run of ours on {env} in {folder}: run the suite there first (without --wall-clock)")
    if max(medians) <= 0:
        raise SystemExit(f"the finished runs of ours on {env} in {folder} record no wall time (empty Monitor files)")
    return float(math.ceil(max(medians)))


def _compare_wall_clock(parser: argparse.ArgumentParser, args: argparse.Namespace, envs: Sequence[str]) -> None:
    # SB3's algorithms on the wall-clock tasks for the wall time of ours: one comparison folder per (task, algorithm)
    algos = args.algos or list(suite_tasks.WALL_CLOCK_EVAL_FREQ)
    wrong = [a for a in algos if a not in suite_tasks.WALL_CLOCK_EVAL_FREQ]
    if wrong:
        parser.error(
            f"argument --algos: with --wall-clock, SB3's algorithms of the wall-clock runs "
            f"({', '.join(suite_tasks.WALL_CLOCK_EVAL_FREQ)}), got {', '.join(wrong)}"
        )
    if any(h.startswith("callback:") for h in args.hyperparams or ()):
        parser.error("argument --hyperparams: not callback with --wall-clock (its runs' callback stops them in time)")
    tasks = [env for env in envs if env in suite_tasks.WALL_CLOCK_TASKS]
    if not tasks:
        parser.error(f"argument --envs: --wall-clock runs on {', '.join(suite_tasks.WALL_CLOCK_TASKS)}, none given")
    failed = 0
    if not args.report_only:
        missing = [f"{env} of {a}" for env in tasks for a in algos if not _has_hyperparams(a, env)]
        if missing:
            parser.error(f"argument --algos: no hyper-parameters for {', '.join(missing)}")
        jobs = []
        for env in tasks:
            # the wall time recorded when the task's first wall-clock runs began (kept on resume, and the same for
            # every algorithm of the task), else the wall time of ours now
            recorded = [
                settings["seconds"]
                for a in suite_tasks.WALL_CLOCK_EVAL_FREQ
                if (settings := _read_settings(wall_clock_folder(args.output, env, a))) is not None
            ]
            seconds = recorded[0] if recorded else our_wall_time(args.output / env, env, suite_tasks.SUITE[env])
            print(f"{env}: {seconds:g} s a run" + (" (recorded)" if recorded else ""))
            for algo in algos:
                settings = {
                    **_suite_settings(env),
                    "steps": suite_tasks.SUITE[env],
                    "eval_freq": suite_tasks.WALL_CLOCK_EVAL_FREQ[algo],
                    "hyperparams": list(args.hyperparams or ()),
                    "seconds": seconds,
                }
                jobs += [Job(wall_clock_folder(args.output, env, algo), settings, algo, seed) for seed in range(args.seeds)]
        # seed by seed, as the suite
        jobs.sort(key=lambda job: job.seed)
        failed = _run_queue(parser, args, jobs)
    _suite_report(args.output, args.report_only)
    if failed:
        raise SystemExit(f"{failed} runs failed: see the <algo>.error.txt files in {args.output}/<env>/wall-clock")


if __name__ == "__main__":
    main()
