"""The checkpoint: an append-only JSON-lines log, each line flushed and fsynced as it is written.

Line 1 is the header: the GA's settings and the number of repeats. Then, in the order they finish,
one ``run`` line per finished run (its result or error, seed, wall time, the genome, the ``stop_at``
it was given and whether it was ``pruned``: stopped early, its result partial) and one ``fitness``
line per candidate once its runs are combined (the fitness, or a bound when ``pruned``). A genome
whose true fitness is asked for after it was pruned gets new ``run`` and ``fitness`` lines, which
supersede the pruned ones; a ``pruning_off`` line records that pruning was found not to be exact
for this study (it stays off on resume). A kill in the middle of a write leaves at most one partial
last line, which :func:`read` drops (and :class:`Checkpoint` cuts off before appending).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Checkpoint", "CheckpointMismatchError", "read"]

FORMAT = 1


class CheckpointMismatchError(ValueError):
    """The checkpoint belongs to a run with other settings."""


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def read(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]], int]:
    """
    Read a checkpoint.

    :param path: the checkpoint file
    :return: the header, the complete records after it, and the byte length of the complete part
    """
    data = Path(path).read_bytes()
    records: list[dict[str, Any]] = []
    good = 0
    header = None
    for line in data.splitlines(keepends=True):
        if not line.endswith(b"\n"):
            break  # a write cut short
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            break
        good += len(line)
        if header is None:
            header = record
        else:
            records.append(record)
    if header is None or header.get("type") != "header":
        raise ValueError(f"{path} is not a GEGA checkpoint (no header line)")
    return header, records, good


class Checkpoint:
    """
    Append-only writer of a checkpoint.

    :param path: the file
    :param header: the header to write (new file) or to check against (``resume=True``)
    :param resume: continue an existing file; False refuses to overwrite one
    """

    def __init__(self, path: str | Path, header: dict[str, Any], resume: bool) -> None:
        self.path = Path(path)
        header = {"type": "header", "format": FORMAT, **_jsonable(header)}
        self.records: list[dict[str, Any]] = []
        if resume and self.path.exists():
            existing, self.records, good = read(self.path)
            if _jsonable(existing) != header:
                differing = sorted(k for k in set(existing) | set(header) if existing.get(k) != header.get(k))
                raise CheckpointMismatchError(
                    f"{self.path} belongs to a run with other settings (differing: {differing}); "
                    "use another checkpoint path, or the same settings to resume"
                )
            with open(self.path, "r+b") as f:
                f.truncate(good)
        elif self.path.exists() and self.path.stat().st_size > 0:
            raise FileExistsError(f"{self.path} exists: pass resume=True to continue it, or choose another path")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_bytes(b"")
            self._append(header)
        self._file = open(self.path, "ab")  # noqa: SIM115 -- kept open for the run, closed by close()

    def _append(self, record: dict[str, Any]) -> None:
        with open(self.path, "ab") as f:
            f.write(json.dumps(record).encode() + b"\n")
            f.flush()
            os.fsync(f.fileno())

    def write(self, record: dict[str, Any]) -> None:
        """Append one record, flushed and fsynced before returning."""
        self._file.write(json.dumps(_jsonable(record)).encode() + b"\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()
