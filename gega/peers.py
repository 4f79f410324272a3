"""What the runs of one candidate tell each other while they run: shared partial results, for shared-bound pruning."""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

__all__ = ["Peers", "peers_key"]

# a worker warns once that its runs cannot share their bounds (the folder is not there or not writable)
_warned = False


def peers_key(index: int, genome: dict[str, float]) -> str:
    """
    The name under which the runs of a candidate share their partial results: its index and a
    digest of its genome (a study replayed after pruning was turned off may breed another genome
    under the same index).
    """
    digest = hashlib.sha1(json.dumps(genome, sort_keys=True).encode()).hexdigest()[:16]
    return f"c{index}-{digest}"


class Peers:
    """
    A run's view of the other runs of its candidate (its peers), given to the ``run`` of a
    :class:`~gega.FitnessByApproximation` with ``shares_bounds=True`` as the keyword ``peers``.

    A run calls :meth:`publish` with its partial result so far (in the form of its result: what it
    would return as :class:`~gega.Pruned` now), and :meth:`others` for the latest partial results
    its peers have published, or the results recorded of them. Every partial result is a beginning
    of what its run finally returns, so a bound computed from one's own partial result and the
    others' holds for the candidate's final results too: the decision it proves is exact, however
    stale the others' values are. Only how soon a run can stop depends on when the others ran (and
    so on the workers), never what the study decides.

    The partial results go through files in a folder that every worker sees (one small JSON file per
    run, replaced atomically). Sharing is a saving, not a requirement: a worker that cannot reach
    the folder (a Dask worker on another machine, for instance) warns once and its runs bound on
    their own, which is still exact. A run whose folder disappears after it has published (its study
    ended and removed it) publishes into nothing, silently.

    :param folder: the folder of the study's shared partial results
    :param key: the candidate's name there (:func:`peers_key`)
    :param repeat: this run's repeat
    :param repeats: the candidate's number of runs
    """

    def __init__(self, folder: str | Path, key: str, repeat: int, repeats: int) -> None:
        self.folder = str(folder)
        self.key = key
        self.repeat = repeat
        self.repeats = repeats
        self._reached = False  # whether this run has published to the folder

    def _path(self, repeat: int) -> str:
        return os.path.join(self.folder, f"{self.key}.{repeat}.json")

    def publish(self, partial: Any) -> None:
        """
        Tell the peers this run's partial result so far.

        :param partial: JSON-serialisable, a beginning of what the run finally returns
        """
        global _warned
        path = self._path(self.repeat)
        temporary = f"{path}.{os.getpid()}.tmp"
        try:
            with open(temporary, "w") as file:
                json.dump(partial, file)
            os.replace(temporary, path)
            self._reached = True
        except OSError as error:
            if self._reached:
                # the folder this run reached is gone: its study ended (stopped, or finished without it) and
                # removed it, so there is no one left to share with
                return
            if not _warned:
                _warned = True
                warnings.warn(
                    f"the runs in this process cannot share their bounds ({error}): each bounds its fitness on its own",
                    RuntimeWarning,
                    stacklevel=2,
                )

    def others(self) -> list[Any]:
        """The latest partial results of the peers, in repeat order; a peer that published nothing yet is left out."""
        found = []
        for repeat in range(self.repeats):
            if repeat == self.repeat:
                continue
            try:
                with open(self._path(repeat)) as file:
                    found.append(json.load(file))
            except (OSError, ValueError):  # not published yet (or the folder is out of reach)
                continue
        return found

    def __repr__(self) -> str:
        return f"Peers({self.folder!r}, {self.key!r}, repeat={self.repeat}, repeats={self.repeats})"
