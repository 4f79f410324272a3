"""The results of a study and the records of its runs: what a checkpoint holds, and the GA replayed from it."""

from __future__ import annotations

import json
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from gega.checkpoint import Checkpoint, read
from gega.core import GEGA, Candidate

__all__ = ["Result", "load_result"]


@dataclass
class Result:
    """
    What a GEGA run found and how: loadable from its checkpoint alone (:func:`load_result`).

    :param settings: the GA's settings
    :param best_genome: the best genome of the final population
    :param best_fitness: its fitness
    :param evaluations: one dict per candidate, in the order the GA made them: ``index``,
        ``generation``, ``genome``, ``fitness`` (a bound when ``pruned``), ``pruned``, ``stop_at``
        (the fitness it had to beat to be accepted), ``accepted`` (whether it replaced its worse
        parent; None for the initial population), ``reused_from`` (memory), ``parents``, ``seeds``,
        ``wall_time`` (seconds, summed over its runs), ``errors``, ``results`` (of each run: a pruned
        run's partial result)
    :param generations: per generation (0: the initial population) the population's ``best``,
        ``mean`` and ``std`` fitness (failed evaluations left out of mean and std, counted in ``failed``)
    :param population: the final population, ``genome`` and ``fitness`` per member
    :param stop_reason: ``"generations"``, ``"threshold"``, or ``"incomplete"`` for a checkpoint of
        a run that has not finished
    """

    settings: dict[str, Any]
    best_genome: dict[str, float] | None
    best_fitness: float | None
    evaluations: list[dict[str, Any]]
    generations: list[dict[str, float]]
    population: list[dict[str, Any]]
    stop_reason: str

    @property
    def n_evaluated(self) -> int:
        """How many genomes the fitness function ran for (the memory's reuses not counted)."""
        return sum(1 for e in self.evaluations if e["reused_from"] is None)

    @property
    def n_pruned(self) -> int:
        """How many of those were pruned: their runs stopped early, their fitness is a bound."""
        return sum(1 for e in self.evaluations if e["reused_from"] is None and e["pruned"])

    def save(self, path: str | Path) -> None:
        """Write the result as JSON."""
        Path(path).write_text(json.dumps(asdict(self), indent=1))


class _Records:
    """
    The checkpoint's records, looked up for a candidate when the GA asks for it.

    Later records supersede earlier ones. A record is used only for the genome it was made for (a
    study replayed after pruning was turned off may breed other genomes under the same index), and a
    pruned one only where its bound settles the request (never for a request with no ``stop_at``).
    """

    def __init__(self, ga: GEGA, repeats: int, records: list[dict[str, Any]]) -> None:
        self.ga = ga
        self.repeats = repeats
        self.runs: dict[tuple[int, int], list[dict[str, Any]]] = {}
        self.fitness: dict[int, list[dict[str, Any]]] = {}
        self.pruning_off: str | None = None
        for record in records:
            self.add(record)

    def add(self, record: dict[str, Any]) -> None:
        if record["type"] == "run":
            self.runs.setdefault((record["candidate"], record["repeat"]), []).append(record)
        elif record["type"] == "fitness":
            self.fitness.setdefault(record["candidate"], []).append(record)
        elif record["type"] == "pruning_off":
            self.pruning_off = record["reason"]

    @staticmethod
    def _same_genome(record: dict[str, Any], genome: dict[str, float]) -> bool:
        return record.get("genome", genome) == genome  # checkpoints written before pruning have no genome

    def fitness_for(self, candidate: Candidate, genome: dict[str, float], stop_at: float | None) -> dict[str, Any] | None:
        """The latest fitness record that answers this request, if any."""
        for record in reversed(self.fitness.get(candidate.index, [])):
            if self._same_genome(record, genome) and (
                not record.get("pruned") or self.ga.bound_settles(record["fitness"], stop_at)
            ):
                return record
        return None

    def run_for(
        self, candidate: Candidate, repeat: int, genome: dict[str, float], stop_at: float | None
    ) -> dict[str, Any] | None:
        """
        The latest run record that answers this request, if any: a pruned run proved its ``stop_at``,
        on its own or with its peers' partial results, which the peers' final results extend.
        """
        for record in reversed(self.runs.get((candidate.index, repeat), [])):
            if self._same_genome(record, genome) and (
                not record.get("pruned") or self.ga.bound_settles(record["stop_at"], stop_at)
            ):
                return record
        return None

    def final_runs(self, candidate: Candidate, genome: dict[str, float]) -> list[dict[str, Any]]:
        """The latest run of each repeat for this genome, in repeat order (a repeat not recorded is left out)."""
        latest = []
        for repeat in range(self.repeats):
            same = [r for r in self.runs.get((candidate.index, repeat), []) if self._same_genome(r, genome)]
            if same:
                latest.append(same[-1])
        return latest

    def combine_error(self, candidate: Candidate, genome: dict[str, float]) -> str | None:
        same = [r for r in self.fitness.get(candidate.index, []) if self._same_genome(r, genome)]
        return same[-1].get("error") if same else None  # the first checkpoints had no error in fitness lines


def _write(record: dict[str, Any], records: _Records, log: Checkpoint | None) -> None:
    if log:
        log.write(record)
    records.add(record)


def _error_text(error: BaseException) -> str:
    return "".join(traceback.format_exception_only(error)).strip()


def _stop_at(ga: GEGA, candidate: Candidate, pruning: bool) -> float | None:
    """
    The ``stop_at`` to evaluate a candidate with: None without pruning. With pruning every run gets
    one, the worst fitness where it may not stop (the initial population; a pruned genome whose true
    fitness is asked for), so that every run of the study checks the assumption its bound rests on.
    """
    if not pruning:
        return None
    return ga.worst_fitness if candidate.pruned or candidate.stop_at is None else candidate.stop_at


def _tell_recorded(ga: GEGA, records: _Records, pruning: bool) -> list[tuple[Candidate, float | None]]:
    """
    Ask the GA for its next candidates and tell it those whose fitness a record answers.

    :param ga: the GA
    :param records: the records to answer from
    :param pruning: whether the candidates' runs get a ``stop_at`` (:func:`_stop_at`)
    :return: the candidates no record answers, each with the ``stop_at`` to evaluate it with
    """
    requests = []
    for c in ga.ask():
        stop_at = _stop_at(ga, c, pruning)
        known = records.fitness_for(c, ga.genome(c), stop_at)
        if known is None:
            requests.append((c, stop_at))
        else:
            ga.tell(c.index, known["fitness"], pruned=bool(known.get("pruned")))
    return requests


def _result(ga: GEGA, records: _Records) -> Result:
    evaluations = []
    for c in ga.candidates:
        genome = ga.genome(c)
        own = records.final_runs(c, genome) if c.evaluated else []
        combine_error = records.combine_error(c, genome) if c.evaluated else None
        evaluations.append(
            dict(
                index=c.index,
                generation=c.generation,
                genome=genome,
                fitness=c.fitness,
                pruned=c.pruned,
                stop_at=c.stop_at,
                accepted=c.accepted,
                reused_from=c.reused_from,
                parents=list(c.parents) if c.parents else None,
                seeds=[r["seed"] for r in own],
                wall_time=sum(r["wall_time"] or 0.0 for r in own),
                errors=[r["error"] for r in own if r["error"]] + ([combine_error] if combine_error else []),
                results=[r["result"] for r in own],
            )
        )
    best = ga.best if ga.population else None
    return Result(
        settings=ga.settings(),
        best_genome=ga.genome(best) if best else None,
        best_fitness=best.fitness if best else None,
        evaluations=evaluations,
        generations=list(ga.stats),
        population=[dict(genome=ga.genome(m), fitness=m.fitness, index=m.index) for m in ga.population],
        stop_reason=ga.stop_reason or "incomplete",
    )


def load_result(path: str | Path) -> Result:
    """
    The result of a run from its checkpoint alone, without the fitness function: the GA is
    replayed from its settings with the recorded fitness values (bounds for pruned genomes).

    :param path: the checkpoint file
    :return: the result (``stop_reason="incomplete"`` when the run had not finished)
    :raises ValueError: for a file that is not a checkpoint, or whose header cannot be read (see
        :func:`gega.checkpoint.read`, which also warns of each other line it skips)
    """
    header, records_list, _ = read(path)
    try:
        ga = GEGA.from_settings(header["settings"])
    except (TypeError, ValueError, KeyError) as error:
        raise ValueError(f"{path}, line 1: the header's settings make no GEGA: {_error_text(error)}") from None
    records = _Records(ga, header["repeats"], records_list)
    pruning = records.pruning_off is None
    while not ga.done:
        if _tell_recorded(ga, records, pruning):
            break  # the checkpoint ends before these candidates' fitness
    return _result(ga, records)
