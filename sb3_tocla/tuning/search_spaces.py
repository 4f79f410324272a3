"""The paper's search space (section V-A): the genes GEGA tunes for each algorithm."""

from __future__ import annotations

import math
from collections.abc import Sequence

from gega import Gene
from sb3_tocla import registry
from sb3_tocla.registry import LEARNING_RATE_RANGE
from sb3_tocla.tuning.sb3_fitness import ALGORITHMS

__all__ = ["middle_genome", "paper_genes"]


def paper_genes(algo_name: str, tolerance: float = 1e-6, mutation_probability: float = 0.5) -> list[Gene]:
    """
    The genes of the paper's hyper-parameter search (section V-A), as the registry gives them
    (:attr:`sb3_tocla.registry.AlgorithmSpec.search_space`): the actor and critic learning rates,
    log-mutated in [1e-6, 1e-1], and for FAC and TOCLA lambda, linearly mutated in [0, 1].
    SB3's own algorithms have one ``learning_rate``, searched in the same range.

    :param algo_name: one of :data:`sb3_tocla.registry.ALGORITHMS`, or of SB3's
        :data:`~sb3_tocla.tuning.sb3_fitness.SB3_ALGORITHMS` (in any case)
    :param tolerance: the memory's absolute tolerance of every gene
    :param mutation_probability: the probability that a gene mutates in a child
    :return: the genes, named as the algorithm's constructor arguments
    """
    name = algo_name.upper() if isinstance(algo_name, str) else algo_name
    if name not in ALGORITHMS:
        raise ValueError(f"algo_name must be one of {sorted(ALGORITHMS)}, got {algo_name!r}")
    if name in registry.ALGORITHMS:
        space = registry.ALGORITHMS[name].search_space
    else:
        space = (registry.GeneRange("learning_rate", *LEARNING_RATE_RANGE, "log"),)
    return [Gene(gene.name, gene.low, gene.high, gene.mutation, mutation_probability, tolerance) for gene in space]


def middle_genome(genes: Sequence[Gene]) -> dict[str, float]:
    """
    The genome in the middle of every gene's bounds: the geometric middle for a log gene, the
    arithmetic one otherwise. A genome any study of these genes may breed, to check a fitness with.

    :param genes: the genes
    :return: gene name -> value
    """
    return {g.name: math.sqrt(g.low * g.high) if g.mutation == "log" else (g.low + g.high) / 2 for g in genes}
