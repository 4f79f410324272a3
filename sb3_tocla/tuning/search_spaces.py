"""The paper's search space (section V-A): the genes GEGA tunes for each algorithm."""

from __future__ import annotations

from gega import Gene
from sb3_tocla.tuning.sb3_fitness import ALGORITHMS

__all__ = ["paper_genes"]

# the paper's bounds of both learning rates, for initialisation and mutation alike
LEARNING_RATE_RANGE = (1e-6, 1e-1)

# the algorithms with a Forward TD(lambda) critic, whose lambda is tuned as well
_WITH_TD_LAMBDA = ("FAC", "TOCLA")


def paper_genes(algo_name: str, tolerance: float = 1e-6, mutation_probability: float = 0.5) -> list[Gene]:
    """
    The genes of the paper's hyper-parameter search (section V-A): the actor and critic learning
    rates, log-mutated in [1e-6, 1e-1], and for FAC and TOCLA lambda, linearly mutated in [0, 1].
    SB3's own algorithms have one ``learning_rate``, searched in the same range.

    :param algo_name: ``"AC"``, ``"CACLA"``, ``"FAC"``, ``"TOCLA"``, or one of SB3's ``"PPO"``,
        ``"A2C"``, ``"SAC"``, ``"TD3"``, ``"DDPG"``
    :param tolerance: the memory's absolute tolerance of every gene
    :param mutation_probability: the probability that a gene mutates in a child
    :return: the genes, named as the algorithm's constructor arguments
    """
    name = algo_name.upper() if isinstance(algo_name, str) else algo_name
    if name not in ALGORITHMS:
        raise ValueError(f"algo_name must be one of {sorted(ALGORITHMS)}, got {algo_name!r}")
    low, high = LEARNING_RATE_RANGE

    def learning_rate(gene_name: str) -> Gene:
        return Gene(gene_name, low, high, "log", mutation_probability, tolerance)

    if ALGORITHMS[name] != "sb3_tocla":
        return [learning_rate("learning_rate")]
    genes = [learning_rate("actor_learning_rate"), learning_rate("critic_learning_rate")]
    if name in _WITH_TD_LAMBDA:
        genes.append(Gene("td_lambda", 0.0, 1.0, "linear", mutation_probability, tolerance))
    return genes
