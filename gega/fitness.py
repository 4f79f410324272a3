"""How a genome's fitness is computed: one function, or repeated runs combined ("fitness by approximation")."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gega.checks import check_flag, check_integer, is_real

__all__ = ["FitnessByApproximation", "Pruned", "PruningError", "as_fitness", "run_seed"]


@dataclass(frozen=True)
class Pruned:
    """
    What a run of a prunable fitness returns when it stopped early: its partial result, which
    already proves that the genome's fitness is no better than the ``stop_at`` it was given (on its
    own, or with the results of the candidate's other runs when the fitness shares its bounds).

    :param result: the partial result (JSON-serialisable, like a whole run's result)
    """

    result: Any


class PruningError(RuntimeError):
    """
    Pruning is not exact for this study: a run given ``stop_at`` found that the assumption its
    bound rests on does not hold (for Equ. 16: an episode's return above B), or a fitness reported a
    bound better than its ``stop_at``. :func:`gega.run` then stops pruning and replays the study
    without it, so that the result is still the one an unpruned study gives.
    """


class FitnessByApproximation:
    """
    A fitness made of ``repeats`` independent runs whose results are combined (the paper's
    "fitness by approximation", Equ. 16). The driver submits each run as its own task, so the runs
    of a child go in parallel.

    A prunable fitness (``prunable=True``) lets the driver stop runs whose genome can no longer
    matter: its runs accept a keyword ``stop_at``, a fitness value (the one the child must beat to be
    accepted). A run may stop as soon as its own partial result proves, whatever the other runs
    return, that the combined fitness will be no better than ``stop_at`` (>= it when minimising); it
    then returns :class:`Pruned` (its partial result). A run that does not stop must return exactly
    what it returns without ``stop_at``. ``combine`` then receives the :class:`Pruned` results as they
    are and returns a bound: a value the true fitness is no better than, itself no better than
    ``stop_at``. See docs/gega.md, "Pruning".

    A prunable fitness may also share its bounds (``shares_bounds=True``): its runs then accept a
    keyword ``peers`` too, a :class:`~gega.Peers` through which each publishes its partial result as
    it goes and reads those of the candidate's other runs, so that a run may stop once its own
    partial result *together with the others' latest* proves the fitness no better than ``stop_at``.
    Each partial result published must be a beginning of what its run returns (the combined fitness
    only grows as the runs go on), so that ``combine`` of the final results is still no better than
    ``stop_at``. A run gets ``peers`` only with ``stop_at``, and may get none (sharing turned off).

    :param run: ``run(genome, seed) -> result``, one run (``run(genome, seed, stop_at=None)`` when
        ``prunable``); picklable for process pools, and its result JSON-serialisable (numbers, lists,
        dicts; numpy arrays are converted) for the checkpoint
    :param combine: ``combine(results) -> fitness``, from the list of the ``repeats`` results in
        repeat order (with :class:`Pruned` among them: a bound, as above). The fitness must be a
        real number (an int or a float, not a string, None or a bool: those are not converted); a
        value that is not, or is not finite (NaN, +-inf), is a failed evaluation, recorded with the
        reason, with the worst fitness
    :param repeats: the number of runs, >= 1
    :param prunable: whether ``run`` takes ``stop_at`` and ``combine`` handles :class:`Pruned`
        results as described above
    :param shares_bounds: whether ``run`` also takes ``peers`` (only with ``prunable``), as above
    """

    def __init__(
        self,
        run: Callable[..., Any],
        combine: Callable[[list], float],
        repeats: int = 2,
        prunable: bool = False,
        shares_bounds: bool = False,
    ) -> None:
        repeats = check_integer("repeats", repeats, 1)
        prunable, shares_bounds = check_flag("prunable", prunable), check_flag("shares_bounds", shares_bounds)
        if shares_bounds and not prunable:
            raise ValueError("shares_bounds=True needs prunable=True: only a prunable fitness's runs have a bound to share")
        if not callable(run) or not callable(combine):
            raise TypeError("run and combine must be callables")
        self.run = run
        self.combine = combine
        self.repeats = repeats
        self.prunable = prunable
        self.shares_bounds = shares_bounds


def check_fitness(value: Any) -> float:
    """
    A fitness value as a float.

    :param value: what a fitness function (or a ``combine``) returned
    :return: it as a float
    :raises TypeError: if it is not a real number (a string, None, a bool, an array...): it is not converted
    :raises ValueError: if it is not finite (NaN, +-inf): such a value is a failed evaluation, whose
        fitness is the worst, whichever way the study optimises
    """
    if not is_real(value):
        raise TypeError(f"the fitness must be a real number (an int or a float), got {value!r} ({type(value).__name__})")
    if not math.isfinite(value):
        raise ValueError(f"the fitness must be finite, got {value!r}")
    return float(value)


class _Single:
    """A plain ``fitness(genome) -> value`` as one run; picklable if the function is."""

    def __init__(self, function: Callable[[dict[str, float]], float]):
        self.function = function

    def __call__(self, genome: dict[str, float], seed: int) -> float:
        return check_fitness(self.function(genome))


def _only(results: Sequence[float]) -> float:
    return float(results[0])


def as_fitness(fitness: Callable[[dict[str, float]], float] | FitnessByApproximation) -> FitnessByApproximation:
    """
    The fitness in its general form: a plain function becomes one run, combined as itself. Its run
    fails (the error is recorded, the genome gets the worst fitness) when the function returns what
    :func:`check_fitness` refuses: not a real number, or not finite.
    """
    if isinstance(fitness, FitnessByApproximation):
        return fitness
    if not callable(fitness):
        raise TypeError(f"fitness must be a callable or a FitnessByApproximation, got {fitness!r}")
    return FitnessByApproximation(_Single(fitness), _only, repeats=1)


def run_seed(master_seed: int, candidate: int, repeat: int) -> int:
    """The seed of one run, derived from (master seed, candidate index, repeat)."""
    return int(np.random.SeedSequence([master_seed, candidate, repeat]).generate_state(1, np.uint32)[0])
