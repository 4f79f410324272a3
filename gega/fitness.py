"""How a genome's fitness is computed: one function, or repeated runs combined ("fitness by approximation")."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["FitnessByApproximation", "as_fitness", "run_seed"]


class FitnessByApproximation:
    """
    A fitness made of ``repeats`` independent runs whose results are combined (the paper's
    "fitness by approximation", Equ. 16). The driver submits each run as its own task, so the runs
    of a child go in parallel.

    :param run: ``run(genome, seed) -> result``, one run; picklable for process pools, and its result
        JSON-serialisable (numbers, lists, dicts; numpy arrays are converted) for the checkpoint
    :param combine: ``combine(results) -> fitness``, from the list of the ``repeats`` results in
        repeat order
    :param repeats: the number of runs, >= 1
    """

    def __init__(self, run: Callable[[dict[str, float], int], Any], combine: Callable[[list], float], repeats: int = 2):
        if not isinstance(repeats, int) or repeats < 1:
            raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
        if not callable(run) or not callable(combine):
            raise TypeError("run and combine must be callables")
        self.run = run
        self.combine = combine
        self.repeats = repeats


class _Single:
    """A plain ``fitness(genome) -> value`` as one run; picklable if the function is."""

    def __init__(self, function: Callable[[dict[str, float]], float]):
        self.function = function

    def __call__(self, genome: dict[str, float], seed: int) -> float:
        return float(self.function(genome))


def _only(results: Sequence[float]) -> float:
    return float(results[0])


def as_fitness(fitness: Callable[[dict[str, float]], float] | FitnessByApproximation) -> FitnessByApproximation:
    """The fitness in its general form: a plain function becomes one run, combined as itself."""
    if isinstance(fitness, FitnessByApproximation):
        return fitness
    if not callable(fitness):
        raise TypeError(f"fitness must be a callable or a FitnessByApproximation, got {fitness!r}")
    return FitnessByApproximation(_Single(fitness), _only, repeats=1)


def run_seed(master_seed: int, candidate: int, repeat: int) -> int:
    """The seed of one run, derived from (master seed, candidate index, repeat)."""
    return int(np.random.SeedSequence([master_seed, candidate, repeat]).generate_state(1, np.uint32)[0])
