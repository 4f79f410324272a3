"""The fitness of a learning curve (the TOCLA paper, Equ. 16) and its bound from runs cut short: pure arithmetic."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["ROUNDING_MARGIN", "area_lower_bound", "area_to_best"]

#: the relative margin by which :func:`area_lower_bound` undercuts its exact value, so that the
#: rounding of both sums can never put :func:`area_to_best` below it (see there)
ROUNDING_MARGIN = 1e-9


def area_to_best(runs: Sequence[Sequence[float]], best: float = 100.0) -> float:
    """
    The area between the best possible return and the mean learning curve (Equ. 16), to minimise::

        fitness = sum_{e=1}^{E} | B - (1/n) sum_{i=1}^{n} R_{i,e} |

    with R_{i,e} the return of episode e in learning run i. The authors' code averaged the per-run
    sums of ``|B - R_{i,e}|`` instead, which by the triangle inequality is >= this value: runs that
    miss B on opposite sides cancel here and not there.

    :param runs: the n learning runs, each the list of its E episode returns (the same E for all)
    :param best: B, the best possible return of an episode
    :return: the fitness, >= 0 (NaN if a return is NaN)
    """
    if len(runs) == 0:
        raise ValueError("runs is empty: area_to_best needs at least one learning run")
    lengths = [len(run) for run in runs]
    if len(set(lengths)) != 1:
        raise ValueError(f"runs must all have the same number of episodes, got lengths {lengths}")
    if lengths[0] == 0:
        raise ValueError("runs have no episodes: area_to_best needs at least one episode return per run")
    returns = np.asarray(runs, dtype=float)  # shape (n, E)
    return float(np.abs(best - returns.mean(axis=0)).sum())


def area_lower_bound(runs: Sequence[Sequence[float]], repeats: int, episodes: int, best: float = 100.0) -> float:
    """
    A lower bound of Equ. 16 from learning runs cut short, valid when no return exceeds B.

    When every R_{i,e} <= B, each term of Equ. 16 is B - mean_i R_{i,e} >= 0, so the fitness is
    (1/n) sum_i sum_e (B - R_{i,e}), a sum of non-negative terms: the episodes run so far give::

        fitness >= (1/n) sum_i sum_{e <= k_i} (B - R_{i,e})

    whatever the episodes not run return (as long as they do not exceed B either). A single run
    bounds the fitness on its own (the other runs' terms are >= 0). The value returned is that sum
    (``math.fsum``, correctly rounded) times (1 - m) less ``2 m E |B|``, with m = :data:`ROUNDING_MARGIN`:
    the rounding errors of :func:`area_to_best` and of this sum are below (n + log2 E + 8) 2^-53
    ``(fitness + 2 E |B|)`` (using ``|B| + |R| <= (B - R) + 2|B|``), far below that margin for any n + E
    under a million, so ``area_to_best(full runs) >= area_lower_bound(their beginnings)`` holds in
    floating point, not only on paper. It grows with every episode added (each term is >= 0 and
    every operation rounds monotonically).

    :param runs: the returns of the episodes each run has completed (a run not started may be left out)
    :param repeats: n, the number of runs of the full fitness
    :param episodes: E, the episodes of each full run
    :param best: B, an upper bound of every episode's return
    :return: the bound (NaN if a return is NaN)
    """
    terms = [best - r for run in runs for r in run]
    if any(term < 0 for term in terms):
        raise ValueError(f"a return exceeds best={best!r}: B is not an upper bound, and the partial sums bound nothing")
    return math.fsum(terms) / repeats * (1.0 - ROUNDING_MARGIN) - 2.0 * ROUNDING_MARGIN * episodes * abs(best)
