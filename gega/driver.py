"""The driver: runs a :class:`~gega.core.GEGA` with an executor, a checkpoint and a progress bar."""

from __future__ import annotations

import json
import pickle
import re
import shutil
import sys
import tempfile
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

from gega.checkpoint import Checkpoint
from gega.checks import check_flag, check_integer, check_real
from gega.core import GEGA
from gega.evaluator import _Evaluator
from gega.fitness import FitnessByApproximation, as_fitness
from gega.pool import _WorkerPool
from gega.results import Result, _error_text, _Records, _result, _tell_recorded, _write

__all__ = ["run"]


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
