"""The checkpoint: an append-only JSON-lines log, each line flushed and fsynced as it is written.

Line 1 is the header: the GA's settings and the number of repeats. Then, in the order they finish,
one ``run`` line per finished run (its result or error, seed, wall time, the genome, the ``stop_at``
it was given and whether it was ``pruned``: stopped early, its result partial) and one ``fitness``
line per candidate once its runs are combined (the fitness, or a bound when ``pruned``). A genome
whose true fitness is asked for after it was pruned gets new ``run`` and ``fitness`` lines, which
supersede the pruned ones; a ``pruning_off`` line records that pruning was found not to be exact
for this study (it stays off on resume).

A kill in the middle of a write leaves at most one partial last line (no newline at its end, or not
decodable), which :func:`read` drops silently (and :class:`Checkpoint` cuts off before appending).
Any other line that cannot be read (not JSON, or not a record of the shape below) is skipped with a
:class:`CheckpointWarning` naming the file and the line, and everything after it is kept: each
record stands for itself, so a lost one costs at most the run it recorded (run again if the fitness
of its genome is not recorded either, missing from the result's runs otherwise). A
file cut while its header was written (empty, or a partial first line and nothing else) holds no
finished work: :class:`Checkpoint` starts it anew.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gega.checks import is_integer, is_real

__all__ = ["Checkpoint", "CheckpointMismatchError", "CheckpointWarning", "read"]

FORMAT = 1

# how every header line starts (json.dumps keeps the insertion order of Checkpoint's header dict)
_HEADER_START = b'{"type": "header"'


class CheckpointMismatchError(ValueError):
    """The checkpoint belongs to a run with other settings."""


class CheckpointWarning(UserWarning):
    """A line of a checkpoint could not be read and was skipped (the rest of the file is used)."""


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


# ---- the shape of each record ------------------------------------------------------------------


def _is_index(value: Any) -> bool:
    return is_integer(value) and value >= 0


def _is_genome(value: Any) -> bool:
    return isinstance(value, dict) and all(isinstance(k, str) and is_real(v) for k, v in value.items())


# per record type: each key it must have, or may have (older checkpoints have no genome, stop_at or
# pruned), with a test of its value and the words that say what the test allows
_Field = tuple[Callable[[Any], bool], str]
_ANY: _Field = (lambda v: True, "anything")
_INDEX: _Field = (_is_index, "an integer >= 0")
_NUMBER: _Field = (is_real, "a number")
_OPTIONAL_NUMBER: _Field = (lambda v: v is None or is_real(v), "a number or null")
_OPTIONAL_TEXT: _Field = (lambda v: v is None or isinstance(v, str), "a string or null")
_GENOME: _Field = (_is_genome, "an object of gene name: number")
_FLAG: _Field = (lambda v: isinstance(v, bool), "true or false")
_REQUIRED: dict[str, dict[str, _Field]] = {
    "run": dict(candidate=_INDEX, repeat=_INDEX, seed=_INDEX, result=_ANY, error=_OPTIONAL_TEXT, wall_time=_OPTIONAL_NUMBER),
    "fitness": dict(candidate=_INDEX, fitness=_NUMBER),
    "pruning_off": dict(reason=(lambda v: isinstance(v, str), "a string")),
}
_OPTIONAL: dict[str, dict[str, _Field]] = {
    "run": dict(genome=_GENOME, stop_at=_OPTIONAL_NUMBER, pruned=_FLAG),
    "fitness": dict(genome=_GENOME, stop_at=_OPTIONAL_NUMBER, pruned=_FLAG, error=_OPTIONAL_TEXT),
    "pruning_off": {},
}


def _record_problem(record: Any) -> str | None:
    """What makes ``record`` no record of a run, a fitness or a ``pruning_off``, or None if nothing."""
    if not isinstance(record, dict):
        return f"a JSON {type(record).__name__}, not an object"
    kind = record.get("type")
    if kind not in _REQUIRED:
        return f"type {kind!r}, not one of {sorted(_REQUIRED)}"
    missing = [key for key in _REQUIRED[kind] if key not in record]
    if missing:
        return f"a {kind} record with no {missing[0]!r}"
    for key, (test, allowed) in {**_REQUIRED[kind], **_OPTIONAL[kind]}.items():
        if key in record and not test(record[key]):
            return f"a {kind} record whose {key!r} is {record[key]!r}, not {allowed}"
    if record.get("pruned") and not is_real(record.get("stop_at")):
        # a pruned record answers a request only through the stop_at its bound was proven against
        return f"a pruned {kind} record with no stop_at"
    return None


def _header_problem(header: Any) -> str | None:
    """What makes ``header`` no GEGA header this module reads, or None if nothing."""
    if not isinstance(header, dict) or header.get("type") != "header":
        return "not a GEGA checkpoint header"
    if header.get("format") != FORMAT:
        return f"written in checkpoint format {header.get('format')!r}; this gega reads format {FORMAT}"
    if not isinstance(header.get("settings"), dict):
        return f"a header whose 'settings' is {header.get('settings')!r}, not an object"
    if not (_is_index(header.get("repeats")) and header["repeats"] >= 1):
        return f"a header whose 'repeats' is {header.get('repeats')!r}, not an integer >= 1"
    return None


def _decode(line: bytes) -> Any:
    """The JSON value of a line; ValueError if it is none (not UTF-8, not JSON, nested too deep)."""
    try:
        return json.loads(line.decode("utf-8"))
    except RecursionError as error:
        raise ValueError("nested too deep") from error


def _parse(path: Path) -> tuple[dict[str, Any] | None, list[dict[str, Any]], int]:
    """
    Read a checkpoint, warning of each line skipped.

    :param path: the checkpoint file
    :return: the header (None for a file cut while its header was written: empty, or a partial first
        line and nothing else), the records after it, and the byte length of the file without a
        partial last line
    :raises ValueError: for a file that is not a GEGA checkpoint, or whose header cannot be read
    """
    lines = path.read_bytes().splitlines(keepends=True)
    if lines:
        try:
            complete = lines[-1].endswith(b"\n")
            if complete:
                _decode(lines[-1])
        except ValueError:
            complete = False
        if not complete:  # a write cut short
            partial = lines.pop()
            if not lines and not (partial.startswith(_HEADER_START) or _HEADER_START.startswith(partial)):
                raise ValueError(f"{path} is not a GEGA checkpoint: its only line is not a GEGA header")
    good = sum(len(line) for line in lines)
    if not lines:
        return None, [], 0
    try:
        header = _decode(lines[0])
    except ValueError as error:
        raise ValueError(
            f"{path}, line 1: the header cannot be read ({error}), so the study's settings cannot be checked; "
            "the file was left as it is: use another checkpoint path"
        ) from None
    problem = _header_problem(header)
    if problem is not None:
        raise ValueError(f"{path}, line 1: {problem}; the file was left as it is: use another checkpoint path")
    records = []
    for number, line in enumerate(lines[1:], start=2):
        try:
            record = _decode(line)
        except ValueError as error:
            problem = f"not a JSON line ({error})"
        else:
            problem = _record_problem(record)
        if problem is None:
            records.append(record)
        else:
            warnings.warn(
                f"{path}, line {number} skipped: {problem}. The lines after it are used; a run it recorded "
                "is run again if the fitness of its genome is not recorded either",
                CheckpointWarning,
                stacklevel=3,
            )
    return header, records, good


def read(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]], int]:
    """
    Read a checkpoint. A partial last line (a write cut short) is dropped; any other line that cannot
    be read is skipped with a :class:`CheckpointWarning` that names the file and the line.

    :param path: the checkpoint file
    :return: the header, the records after it, and the byte length of the file without a partial last line
    :raises ValueError: for a file that is not a GEGA checkpoint, whose header cannot be read, or that
        has no complete header (cut while it was written: :class:`Checkpoint` with ``resume=True``
        starts such a file anew)
    """
    header, records, good = _parse(Path(path))
    if header is None:
        raise ValueError(f"{path} has no complete header (it was cut while it was written): there is nothing to read")
    return header, records, good


def _differences(old: Any, new: Any, path: str = "") -> list[str]:
    """Each setting that differs, by its path (``settings.genes[0].sigma``), with both values."""
    if isinstance(old, dict) and isinstance(new, dict):
        found = []
        for key in sorted(set(old) | set(new), key=str):
            where = f"{path}.{key}" if path else str(key)
            if key not in old:
                found.append(f"{where}: absent in the checkpoint, {new[key]!r} now")
            elif key not in new:
                found.append(f"{where}: {old[key]!r} in the checkpoint, absent now")
            else:
                found += _differences(old[key], new[key], where)
        return found
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [d for i, (a, b) in enumerate(zip(old, new, strict=True)) for d in _differences(a, b, f"{path}[{i}]")]
    return [] if old == new else [f"{path}: {old!r} in the checkpoint, {new!r} now"]


class Checkpoint:
    """
    Append-only writer of a checkpoint.

    A file with no complete header (empty, or cut while its header was written) holds no finished
    work: it is started anew, with or without ``resume``.

    :param path: the file
    :param header: the header to write (new file) or to check against (``resume=True``)
    :param resume: continue an existing file; False refuses to overwrite one
    """

    def __init__(self, path: str | Path, header: dict[str, Any], resume: bool) -> None:
        self.path = Path(path)
        # as it reads back from the file, to compare it with the header there
        header = json.loads(json.dumps({"type": "header", "format": FORMAT, **_jsonable(header)}))
        self.records: list[dict[str, Any]] = []
        existing, records, good = _parse(self.path) if self.path.exists() else (None, [], 0)
        if existing is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_bytes(b"")
            self._append(header)
        elif not resume:
            raise FileExistsError(f"{self.path} exists: pass resume=True to continue it, or choose another path")
        elif existing != header:
            differing = "; ".join(_differences(existing, header))
            raise CheckpointMismatchError(
                f"{self.path} belongs to a run with other settings ({differing}); "
                "use another checkpoint path, or the same settings to resume"
            )
        else:
            self.records = records
            with open(self.path, "r+b") as f:
                f.truncate(good)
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
