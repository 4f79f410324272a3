"""
The folder of a comparison and its reading: the names of its algorithms and of the folders the Zoo
logs their runs in, the records the runner writes (``comparison.json``, each run's ``run.json``),
and a finished run read back from the Zoo's files (its Monitor files and ``evaluations.npz``). The
runner (:mod:`sb3_tocla.zoo.runner`), the reports (:mod:`sb3_tocla.zoo.report`,
:mod:`sb3_tocla.zoo.suite_report`) and the command line (:mod:`sb3_tocla.zoo.comparison`) all read
a folder through this module.

A file that cannot be read (cut short by a full disk or a copy, garbage, another program's file) is
a ``ValueError`` that names it: a run with one is left out of a report, with a warning; a
``comparison.json`` that cannot be read is rebuilt from the settings its finished runs record.

Layout of a comparison's folder::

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

A suite's folder holds one such folder per task, ``<output>/<env>/``, and those of SB3's wall-clock
runs in ``<output>/<env>/wall-clock/<algo>/``.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import warnings
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_tocla import registry
from sb3_tocla.zoo import ALGORITHMS
from sb3_tocla.zoo.curves import merge_episodes, wall_time_at

__all__ = [
    "ALGOS",
    "PAPER_VARIANTS",
    "SETTINGS",
    "json_default",
    "label",
    "load_run",
    "load_runs",
    "read_evaluations",
    "read_monitor",
    "read_record",
    "read_settings",
    "run_folder",
    "set_aside",
    "setting",
    "wall_clock_folder",
    "write_atomic",
    "zoo_algo",
    "zoo_log",
]

#: the paper's four with the paper's settings, each trained by the Zoo as its algorithm with
#: ``sb3_tocla/zoo/hyperparams/paper/<algo>.yml``
PAPER_VARIANTS = tuple(f"{spec.zoo_name}_paper" for spec in registry.ALGORITHMS.values())

#: every algorithm of the comparison by its Zoo name, ours (:data:`sb3_tocla.zoo.ALGORITHMS`) first
ALGOS = (*ALGORITHMS, *PAPER_VARIANTS, "sac", "td3", "ppo", "a2c")
#: the settings every run of a comparison shares, recorded in its ``comparison.json``
SETTINGS = ("env", "steps", "eval_freq", "eval_episodes", "hyperparams", "seconds")
# the value of a setting that a comparison.json written before it existed lacks
_UNSET = {"hyperparams": [], "seconds": None}


def zoo_algo(algo: str) -> str:
    """
    The name the Zoo's ``--algo`` takes for an algorithm of the comparison.

    :param algo: a name of :data:`ALGOS`
    :return: the name, without ``_paper`` for the paper's settings
    """
    return algo.removesuffix("_paper") if algo in PAPER_VARIANTS else algo


def label(algo: str) -> str:
    """
    The name of an algorithm in tables and plots: our class names, SB3's algorithms in capitals.

    :param algo: a name of :data:`ALGOS`
    :return: the name, followed by ``(paper)`` for the paper's settings
    """
    name = ALGORITHMS[zoo_algo(algo)].__name__ if zoo_algo(algo) in ALGORITHMS else algo.upper()
    return f"{name} (paper)" if algo in PAPER_VARIANTS else name


def run_folder(output: Path, seed: int, algo: str) -> Path:
    """
    Where the Zoo's train (``-f`` its parent) logs a run.

    :param output: the comparison's folder
    :param seed: the seed
    :param algo: a name of :data:`ALGOS`
    :return: ``runs/seed_<seed>/<algo>/``, or ``runs/seed_<seed>/paper/<algo>/`` for the paper's settings
    """
    seed_folder = output / "runs" / f"seed_{seed}"
    return seed_folder / "paper" / zoo_algo(algo) if algo in PAPER_VARIANTS else seed_folder / algo


def zoo_log(folder: Path, env: str) -> Path:
    """
    The Zoo's log folder of a run: its Monitor files, ``evaluations.npz`` and model.

    :param folder: the run's folder (:func:`run_folder`)
    :param env: the environment id
    :return: ``<folder>/<env>_1``
    """
    return folder / f"{env}_1"


def wall_clock_folder(output: Path, env: str, algo: str) -> Path:
    """
    The comparison folder of an SB3 algorithm's wall-clock runs on a task of the suite.

    :param output: the suite's folder
    :param env: the task
    :param algo: the Zoo name of SB3's algorithm
    :return: ``<output>/<env>/wall-clock/<algo>``
    """
    return output / env / "wall-clock" / algo


def write_atomic(path: Path, text: str) -> None:
    """
    Write a file whole: a kill while writing leaves the old file or none, never half of one (a
    ``run.json`` marks a run finished).

    :param path: the file
    :param text: its content
    """
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_record(path: Path, keys: Sequence[str] = ()) -> dict[str, Any]:
    """
    A JSON object the runner wrote (``run.json``, ``comparison.json``).

    :param path: the file
    :param keys: the keys it must have
    :return: the object
    :raises ValueError: naming the file, where it is not one (cut short by a full disk or a copy,
        garbage, another program's file) or lacks one of ``keys``
    """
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


def set_aside(path: Path, name: Path) -> Path:
    """
    Keep a file that cannot be read, rather than delete it (it may be all that is left of a run),
    under a name no reader looks at.

    :param path: the file
    :param name: the name to set it aside under, before its ``.broken-<time>`` suffix
    :return: where it is now
    """
    aside = name.with_name(f"{name.name}.broken-{time.strftime('%Y%m%d-%H%M%S')}")
    os.replace(path, aside)
    return aside


def json_default(value: Any) -> Any:
    """
    The ``default`` of ``json.dumps`` for the reports' summaries: numpy's scalars as Python's.

    :param value: what ``json`` cannot write itself
    :return: the Python scalar
    :raises TypeError: for anything else
    """
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value)}")


def setting(settings: dict[str, Any], key: str) -> Any:
    """
    A setting's value, or the one a record written before the setting existed means.

    :param settings: a comparison's settings (its ``comparison.json``, or a run's ``run.json``)
    :param key: a name of :data:`SETTINGS`
    :return: the value
    """
    return settings.get(key, _UNSET.get(key))


def read_settings(output: Path) -> dict[str, Any] | None:
    """
    The settings of the comparison in a folder. A ``comparison.json`` that cannot be read is
    rebuilt from the settings its finished runs record (each ``run.json`` holds them), with a
    warning, the broken file set aside.

    :param output: the comparison's folder
    :return: the settings; None if the folder holds no comparison
    :raises SystemExit: when its ``comparison.json`` cannot be read and its finished runs record no
        settings or different ones
    """
    path = output / "comparison.json"
    if not path.exists():
        return None
    try:
        return read_record(path)
    except ValueError as error:
        broken = str(error)
    recorded = []
    for record_path in sorted(output.glob("runs/seed_*/**/run.json")):
        with contextlib.suppress(ValueError):  # a run's broken record tells nothing
            record = read_record(record_path, ("env", "steps"))
            recorded.append({key: record[key] for key in SETTINGS if key in record})
    distinct = {json.dumps({key: setting(r, key) for key in SETTINGS}, sort_keys=True) for r in recorded}
    if len(distinct) != 1:
        why = "no finished run records its settings" if not distinct else "its finished runs record different settings"
        fix = "delete it to start the comparison afresh" if not distinct else "restore it from a copy"
        raise SystemExit(f"{broken}, and {why}: {fix}, or choose another --output")
    settings = recorded[0]
    aside = set_aside(path, path)
    write_atomic(path, json.dumps(settings, indent=2) + "\n")
    warnings.warn(
        f"{broken}: rebuilt from the settings its {len(recorded)} finished runs record; the broken file is kept as {aside}",
        stacklevel=2,
    )
    return settings


def read_monitor(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    SB3's Monitor file: a JSON comment line, the header ``r,l,t``, then one line per finished episode.

    :param path: the file
    :return: each episode's return, length and end time (seconds since the env was made)
    :raises ValueError: naming the file, where it is not one
    """
    try:
        lines = path.read_text().splitlines()
        if len(lines) < 2 or not lines[1].startswith("r,l,t"):
            raise ValueError("no 'r,l,t' header")
        rows = [line.split(",")[:3] for line in lines[2:] if line.strip()]
        table = np.array(rows, dtype=float).reshape(-1, 3)
    except ValueError as error:  # a header, a number or a character that is not one
        raise ValueError(f"{path} is not a Monitor file of SB3 ({error})") from None
    return table[:, 0], table[:, 1].astype(np.int64), table[:, 2]


def read_evaluations(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """
    The evaluations of a run, from the Zoo's ``evaluations.npz``.

    :param path: the file
    :return: the steps of each evaluation and its mean return over its episodes
    :raises ValueError: naming the file, where it cannot be read
    """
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
    :return: ``curve`` (:class:`~sb3_tocla.zoo.curves.RunCurve`), ``eval_steps``, ``eval_returns``
        (the mean return of each evaluation), ``wall_time_s``; None if the run has not finished, or
        if one of its files cannot be read (a warning names it)
    """
    folder = run_folder(output, seed, algo)
    if not (folder / "run.json").exists():
        return None
    log = zoo_log(folder, env)
    try:
        record = read_record(folder / "run.json", ("wall_time_s",))
        episodes = [read_monitor(monitor) for monitor in sorted(log.glob("*.monitor.csv"))]
        eval_steps, eval_returns = read_evaluations(log / "evaluations.npz")
    except ValueError as error:
        warnings.warn(f"{error}: the run is left out of the report", stacklevel=2)
        return None
    return {
        "curve": merge_episodes(episodes),
        "eval_steps": eval_steps,
        "eval_returns": eval_returns,
        "wall_time_s": float(record["wall_time_s"]),
    }


def load_runs(folder: Path, env: str, algo: str) -> list[dict[str, Any]]:
    """
    The finished runs of one algorithm on one task of the suite, seed by seed, with each
    evaluation's wall time. A run with no evaluation or no Monitor file (stopped by a wall-clock
    budget before its first evaluation), or with a file that cannot be read, is left out with a
    warning.

    :param folder: the task's comparison folder
    :param env: the task
    :param algo: the Zoo name of the algorithm
    :return: for each run, :func:`load_run`'s data and its ``seed``, ``steps_per_s`` and ``steps``
        (from its ``run.json``), ``machine`` (the CPU's model name, None where its ``run.json`` does
        not record it), ``eval_wall_s`` (the wall-clock seconds of each evaluation), and
        ``monitor_steps`` and ``monitor_times`` (the cumulative steps and the seconds at each episode's
        end, of its first environment)
    """
    runs = []
    for seed_folder in sorted(folder.glob("runs/seed_*"), key=lambda p: int(p.name.split("_")[1])):
        seed = int(seed_folder.name.split("_")[1])
        run_path = run_folder(folder, seed, algo)
        if not (run_path / "run.json").exists():
            continue
        log = zoo_log(run_path, env)
        monitors = sorted(log.glob("*.monitor.csv"))
        if not monitors or not (log / "evaluations.npz").exists():
            # a run stopped (by a wall-clock budget) before its first evaluation, or a folder not the Zoo's
            warnings.warn(f"{run_path} has no evaluation or no Monitor file: left out of the report", stacklevel=2)
            continue
        try:
            record = read_record(run_path / "run.json", ("steps", "steps_per_s"))
        except ValueError as error:
            warnings.warn(f"{error}: the run is left out of the report", stacklevel=2)
            continue
        run = load_run(folder, seed, algo, env)
        if run is None:  # a file it cannot read, named in its warning
            continue
        _, lengths, times = read_monitor(monitors[0])
        run["seed"] = seed
        run["steps_per_s"] = float(record["steps_per_s"])
        run["steps"] = int(record["steps"])
        run["machine"] = record.get("machine", {}).get("cpu")  # None: a run from before run.json recorded it
        run["eval_wall_s"] = wall_time_at(run["eval_steps"], np.cumsum(lengths), times)
        run["monitor_steps"], run["monitor_times"] = np.cumsum(lengths), times
        runs.append(run)
    return runs
