"""The arithmetic of the report: selections, summaries and splits of the experiments' numbers (numpy only)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_tocla.experiments.paper import TABLE_IV_GENERATIONS, TABLE_V_EPISODES

__all__ = [
    "AVERAGES",
    "best_fitness_by_generation",
    "mean_std",
    "select_hyperparameters",
    "solved_runs",
    "table_iv_rows",
    "table_v_rows",
]

#: how :func:`select_hyperparameters` averages the learning rates
AVERAGES = ("arithmetic", "log")


def mean_std(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """
    The mean and the (population, ddof=0) standard deviation.

    :param values: the values (at least one)
    :return: ``(mean, std)``
    """
    array = np.asarray(values, dtype=float)
    if array.size == 0:
        raise ValueError("mean_std needs at least one value")
    return float(array.mean()), float(array.std())


def select_hyperparameters(best_genomes: Sequence[dict[str, float]], average: str = "arithmetic") -> dict[str, float]:
    """
    The values a performance experiment runs with: the mean over optimisation runs of each run's
    best genome, as the paper did (Table III).

    :param best_genomes: the best genome of each optimisation run, gene name -> value
    :param average: ``"arithmetic"`` (the paper's mean) or ``"log"``: the learning rates (genes whose
        name ends in ``learning_rate``) averaged in log space, their geometric mean; other genes
        (lambda) are averaged arithmetically either way
    :return: gene name -> selected value
    """
    if average not in AVERAGES:
        raise ValueError(f"average must be one of {AVERAGES}, got {average!r}")
    if not best_genomes:
        raise ValueError("select_hyperparameters needs the best genome of at least one optimisation run")
    names = list(best_genomes[0])
    if any(sorted(g) != sorted(names) for g in best_genomes):
        raise ValueError(f"the best genomes do not all have the genes {names}")
    selected = {}
    for name in names:
        values = np.array([g[name] for g in best_genomes], dtype=float)
        if average == "log" and name.endswith("learning_rate"):
            selected[name] = float(np.exp(np.log(values).mean()))
        else:
            selected[name] = float(values.mean())
    return selected


def table_iv_rows(generations: int) -> list[int]:
    """
    The generations of Table IV's rows for a study of ``generations`` children: the paper's rows
    (25, 50, 100, 150, ..., 400 children bred, and 0: the initial population), scaled to the study.

    :param generations: T_max of the study
    :return: increasing generations, from 0 to ``generations``
    """
    fractions = [(g + 1) / 400 for g in TABLE_IV_GENERATIONS[1:]]
    rows = [0, *(round(generations * f) for f in fractions)]
    return sorted(set(rows))


def table_v_rows(episodes: int) -> list[int]:
    """
    The episodes (counted from 0) of Table V's rows for runs of ``episodes`` episodes: the paper's
    (0, 9, 19, ..., 99) that the runs have, and the last episode when the runs are shorter than 100.

    :param episodes: the episodes of each learning run
    :return: increasing episode indices
    """
    rows = [e for e in TABLE_V_EPISODES if e < episodes]
    if episodes - 1 < TABLE_V_EPISODES[-1] and episodes - 1 not in rows:
        rows.append(episodes - 1)
    return rows


def best_fitness_by_generation(generation_stats: Sequence[dict[str, float]], generations: int) -> np.ndarray:
    """
    The population's best fitness after each generation of one study, carried forward past its end
    (a study stopped at its threshold keeps its best).

    :param generation_stats: the study's ``Result.generations`` (entry g: after g children)
    :param generations: the length wanted, T_max
    :return: shape (generations + 1,)
    """
    best = np.array([s["best"] for s in generation_stats], dtype=float)
    if best.size == 0:
        raise ValueError("the study has no generation yet")
    if best.size < generations + 1:
        best = np.concatenate([best, np.full(generations + 1 - best.size, best[-1])])
    return best[: generations + 1]


def solved_runs(returns: np.ndarray, threshold: float = 80.0, last: int = 10) -> np.ndarray:
    """
    Which learning runs solved the task: the mean return of their last ``last`` episodes is above ``threshold``.

    :param returns: shape (runs, episodes)
    :param threshold: the return the mean must exceed
    :param last: the episodes averaged
    :return: a boolean array, shape (runs,)
    """
    returns = np.asarray(returns, dtype=float)
    if returns.ndim != 2:
        raise ValueError(f"returns must have shape (runs, episodes), got {returns.shape}")
    return returns[:, -last:].mean(axis=1) > threshold
