"""
The paper's four algorithms in one place: for each, its name, its class, the genes GEGA tunes
(the paper's search space, section V-A), the paper's Table III and the settings of the paper's
authors' code.

The tuning (:mod:`sb3_tocla.tuning`), the experiments (:mod:`sb3_tocla.experiments`) and the Zoo
integration (:mod:`sb3_tocla.zoo`) read the algorithms from :data:`ALGORITHMS`, in the paper's
order. The classes' default learning rates and lambda are Table III's means as well; a test checks
that they equal :attr:`AlgorithmSpec.table_iii`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_tocla.ac import AC
from sb3_tocla.cacla import CACLA
from sb3_tocla.fac import FAC
from sb3_tocla.tocla import TOCLA

__all__ = ["ALGORITHMS", "LEARNING_RATE_RANGE", "AlgorithmSpec", "GeneRange"]

#: the paper's bounds of every learning rate, for initialisation and mutation alike
LEARNING_RATE_RANGE = (1e-6, 1e-1)


@dataclass(frozen=True)
class GeneRange:
    """
    One gene of the paper's search space: a constructor argument and how GEGA searches it.

    :param name: the constructor argument it sets
    :param low: its lower bound
    :param high: its upper bound
    :param mutation: ``"log"`` or ``"linear"``, as :class:`gega.Gene` takes it
    """

    name: str
    low: float
    high: float
    mutation: str


@dataclass(frozen=True)
class AlgorithmSpec:
    """
    What the package knows of one of the paper's algorithms.

    :param algorithm_class: its class
    :param search_space: the genes GEGA tunes, in the paper's order
    :param table_iii: the paper's Table III: per gene, the mean and standard deviation of its best
        value over ten optimisation runs
    :param authors_variant: the constructor arguments that do what the paper's authors' code did
        (docs/reproduction.md)
    """

    algorithm_class: type[BaseAlgorithm]
    search_space: tuple[GeneRange, ...]
    table_iii: Mapping[str, tuple[float, float]]
    authors_variant: Mapping[str, Any]

    def __post_init__(self) -> None:
        # read-only views: every module shares these objects
        object.__setattr__(self, "table_iii", MappingProxyType(dict(self.table_iii)))
        object.__setattr__(self, "authors_variant", MappingProxyType(dict(self.authors_variant)))

    @property
    def name(self) -> str:
        """Its name, as the paper writes it: ``"TOCLA"``."""
        return self.algorithm_class.__name__

    @property
    def zoo_name(self) -> str:
        """The name the RL Baselines3 Zoo's ``--algo`` takes: ``"tocla"``."""
        return self.name.lower()

    def paper_values(self) -> dict[str, float]:
        """The means of Table III, as constructor arguments (gene name -> value)."""
        return {gene: mean for gene, (mean, _) in self.table_iii.items()}


# every algorithm tunes both learning rates; those with a Forward TD(lambda) critic tune lambda too
_LEARNING_RATES = tuple(
    GeneRange(name, *LEARNING_RATE_RANGE, "log") for name in ("actor_learning_rate", "critic_learning_rate")
)
_TD_LAMBDA = GeneRange("td_lambda", 0.0, 1.0, "linear")

#: the paper's algorithms by name, in its tables' order
ALGORITHMS: Mapping[str, AlgorithmSpec] = MappingProxyType(
    {
        spec.name: spec
        for spec in (
            AlgorithmSpec(
                AC,
                _LEARNING_RATES,
                table_iii={
                    "actor_learning_rate": (0.0005309958359, 0.0005181446729),
                    "critic_learning_rate": (0.0008687286902, 0.0003795707839),
                },
                authors_variant={"bootstrap_time_limits": False},
            ),
            AlgorithmSpec(
                CACLA,
                _LEARNING_RATES,
                table_iii={
                    "actor_learning_rate": (0.004333557417, 0.003041052691),
                    "critic_learning_rate": (0.0007373596187, 0.0004422380522),
                },
                authors_variant={
                    "bootstrap_time_limits": False,
                    "actor_update": "episode_replay",
                    "critic_update": "episode_replay",
                },
            ),
            AlgorithmSpec(
                FAC,
                (*_LEARNING_RATES, _TD_LAMBDA),
                table_iii={
                    "actor_learning_rate": (0.001369217032, 0.0008807837024),
                    "critic_learning_rate": (0.001266006463, 0.0003773732798),
                    "td_lambda": (0.0413122279, 0.03605573309),
                },
                authors_variant={"bootstrap_time_limits": False},
            ),
            AlgorithmSpec(
                TOCLA,
                (*_LEARNING_RATES, _TD_LAMBDA),
                table_iii={
                    "actor_learning_rate": (0.00259986294, 0.001863315567),
                    "critic_learning_rate": (0.001125209337, 0.001352974874),
                    "td_lambda": (0.5306405172, 0.2657877008),
                },
                authors_variant={"bootstrap_time_limits": False, "actor_update": "episode_replay"},
            ),
        )
    }
)
