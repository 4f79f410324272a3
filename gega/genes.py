"""Genes: one hyper-parameter each, with its bounds, initial range, mutation and tolerance (Table II)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gega.checks import check_real

__all__ = ["MUTATION_TYPES", "Gene"]

MUTATION_TYPES = ("linear", "log", "gaussian")

# the numeric fields of a gene, with what each may be, and those that may be None
_NUMBERS = dict(
    low="a finite number",
    high="a finite number",
    mutation_probability="a number in [0, 1]",
    tolerance="a number >= 0",
    sigma="a number > 0",
    init_low="a number in [low, high]",
    init_high="a number in [low, high]",
)
_OPTIONAL = ("sigma", "init_low", "init_high")


@dataclass(frozen=True)
class Gene:
    """
    One real-valued gene.

    :param name: the parameter's name (the key of the genome handed to the fitness)
    :param low: lower bound of the search space
    :param high: upper bound, > low
    :param mutation: ``"linear"`` (redraw uniformly in the bounds), ``"log"`` (redraw log-uniformly
        in the bounds: needs low > 0) or ``"gaussian"`` (add N(0, sigma^2), clip to the bounds)
    :param mutation_probability: probability that the gene mutates in a child, in [0, 1]
    :param tolerance: absolute tolerance of the memory: a child whose every gene is within its
        tolerance of a past genome is not evaluated again; >= 0
    :param sigma: standard deviation of the gaussian mutation, > 0 (gaussian genes only)
    :param init_low: lower end of the initial range (default: ``low``)
    :param init_high: upper end of the initial range (default: ``high``)
    """

    name: str
    low: float
    high: float
    mutation: str = "linear"
    mutation_probability: float = 0.5
    tolerance: float = 0.0
    sigma: float | None = None
    init_low: float | None = None
    init_high: float | None = None

    def __post_init__(self) -> None:
        where = f"gene {self.name!r}"
        # numpy's numbers are kept as Python's, so that the settings go to JSON as they are
        for field, allowed in _NUMBERS.items():
            value = getattr(self, field)
            if value is not None or field not in _OPTIONAL:
                object.__setattr__(
                    self, field, check_real(f"{where}: {field}", value, allowed, finite=field in ("low", "high"))
                )
        if not self.low < self.high:
            raise ValueError(f"{where}: low must be < high, got low={self.low!r}, high={self.high!r}")
        if self.mutation not in MUTATION_TYPES:
            raise ValueError(f"{where}: mutation must be one of {MUTATION_TYPES}, got {self.mutation!r}")
        if self.mutation == "log" and not self.low > 0:
            raise ValueError(f"{where}: a log gene needs low > 0, got low={self.low!r}")
        if self.mutation == "gaussian":
            if self.sigma is None or not self.sigma > 0:
                raise ValueError(f"{where}: a gaussian gene needs sigma > 0, got sigma={self.sigma!r}")
        elif self.sigma is not None:
            raise ValueError(f"{where}: sigma is only for gaussian genes, got sigma={self.sigma!r}")
        if not 0.0 <= self.mutation_probability <= 1.0:
            raise ValueError(f"{where}: mutation_probability must be in [0, 1], got {self.mutation_probability!r}")
        if not self.tolerance >= 0.0:
            raise ValueError(f"{where}: tolerance must be >= 0, got {self.tolerance!r}")
        lo, hi = self.initial_range
        if not self.low <= lo < hi <= self.high:
            raise ValueError(
                f"{where}: the initial range must satisfy low <= init_low < init_high <= high, got [{lo!r}, {hi!r}]"
            )

    @property
    def initial_range(self) -> tuple[float, float]:
        """The range the initial population is drawn from."""
        return (
            self.low if self.init_low is None else self.init_low,
            self.high if self.init_high is None else self.init_high,
        )

    def draw_initial(self, rng: np.random.Generator) -> float:
        """A value for the initial population: log-uniform for log genes, uniform otherwise."""
        lo, hi = self.initial_range
        if self.mutation == "log":
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return float(rng.uniform(lo, hi))

    def mutate(self, value: float, rng: np.random.Generator) -> float:
        """The mutated value, always inside the bounds."""
        if self.mutation == "linear":
            return float(rng.uniform(self.low, self.high))
        if self.mutation == "log":
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        assert self.sigma is not None
        return float(np.clip(value + rng.normal(0.0, self.sigma), self.low, self.high))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
