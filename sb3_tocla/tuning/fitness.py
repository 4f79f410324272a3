"""The fitness of a learning curve (the TOCLA paper, Equ. 16): pure arithmetic, no torch and no SB3."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["area_to_best"]


def area_to_best(runs: Sequence[Sequence[float]], best: float = 100.0) -> float:
    """
    The area between the best possible return and the mean learning curve (Equ. 16), to minimise:

        fitness = sum_{e=1}^{E} | B - (1/n) sum_{i=1}^{n} R_{i,e} |

    with R_{i,e} the return of episode e in learning run i. The authors' code averaged the per-run
    sums of |B - R_{i,e}| instead, which by the triangle inequality is >= this value: runs that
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
