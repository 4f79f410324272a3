"""The GEGA core: a steady-state genetic algorithm as an ask/tell state machine.

No processes, files or clocks here: :meth:`GEGA.ask` hands out the genomes to evaluate and
:meth:`GEGA.tell` takes their fitness. A driver (:func:`gega.run`) owns the executor, the checkpoint
and the progress bar. Given its seed and the fitness values it is told, the core's trajectory is
fully determined, which is what makes a run resumable by replaying its finished evaluations.

Pruning: every child carries ``stop_at``, the fitness it must beat to be accepted as known when it
is bred. A child may be told a bound instead of its fitness (``tell(..., pruned=True)``): a value no
better than ``stop_at`` that its true fitness is no better than. Such a child is rejected, as it
would be with its true fitness, since the slots of its parents only get better before it is applied.
When the memory would reuse a pruned genome's bound for a decision the bound does not settle, the
core asks for that genome again (``ask`` returns it with ``pruned`` still True) to be told its true
fitness. So the population, the decisions and the statistics are those of the unpruned run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gega.checks import check_flag, check_integer, check_real, is_integer
from gega.genes import Gene

__all__ = ["GEGA", "Candidate"]


@dataclass
class Candidate:
    """
    A genome the GA made: an initial member or a child.

    :param index: its number, in the order the GA made it (0 to P - 1: the initial population)
    :param generation: 0 for the initial population, g for the child of generation g
    :param values: the gene values, in the order of the genes
    :param parents: the population slots of its two parents (children only)
    :param reused_from: the index of the past candidate whose fitness it reuses (memory), or None
    :param fitness: its fitness once known (a bound when ``pruned``)
    :param stop_at: the fitness it must beat to be accepted, as known when it was bred: its worse
        parent's (None for the initial population, or when that is not finite). Its evaluation may
        stop once its fitness is proven no better than this
    :param pruned: whether ``fitness`` is only a bound, no better than ``stop_at``, that its true
        fitness is no better than
    :param accepted: whether it took its worse parent's slot (None until it is applied, and for
        the initial population)
    """

    index: int
    generation: int
    values: np.ndarray
    parents: tuple[int, int] | None = None
    reused_from: int | None = None
    fitness: float | None = None
    stop_at: float | None = None
    pruned: bool = False
    accepted: bool | None = None

    @property
    def evaluated(self) -> bool:
        """Whether the fitness function ran for it (False for a genome the memory skipped)."""
        return self.reused_from is None


@dataclass
class _Round:
    children: list[Candidate] = field(default_factory=list)


class GEGA:
    """
    GEGA, the steady-state genetic algorithm of the TOCLA paper (section IV-D, Algorithm 1).

    The initial population of ``population_size`` genomes is evaluated; then every generation two
    parents are chosen by tournaments, a child is bred by uniform crossover and mutation, evaluated
    (unless the memory finds a past genome within tolerance) and, if it is better than the worse
    parent, takes that parent's place. With ``batch`` > 1, that many children are bred from the same
    population and evaluated together, then applied in order, one generation each. A child may be
    told a bound instead of its fitness (pruning: see the module's docstring and docs/gega.md).

    :param genes: the genes, one per hyper-parameter
    :param population_size: P, >= 2 and > ``tournament_size`` is not required, but >= it
    :param generations: T_max, the number of children (generations) at most
    :param minimise: minimise the fitness (True) or maximise it (False); nothing else is read as either
    :param tournament_size: members drawn for each tournament (the paper: 4)
    :param threshold: T_threshold: the run may stop early once the best fitness reaches it
        (None: never stop early)
    :param termination_generations: T_gen: with the threshold reached, stop after this many
        generations without an improvement of the best fitness
    :param batch: children bred and evaluated together per round (1: the paper's loop)
    :param seed: seed of the GA's random generator, an integer >= 0 (None: a random one, recorded in ``seed``)

    The integers may be numpy's (``np.int64``), not bools; a bad value raises a ``ValueError`` naming its parameter.
    """

    def __init__(
        self,
        genes: Sequence[Gene],
        population_size: int = 8,
        generations: int = 400,
        minimise: bool = True,
        tournament_size: int = 4,
        threshold: float | None = None,
        termination_generations: int = 0,
        batch: int = 1,
        seed: int | None = None,
    ) -> None:
        genes = list(genes)
        if not genes or not all(isinstance(g, Gene) for g in genes):
            raise ValueError("genes must be a non-empty list of gega.Gene")
        if len({g.name for g in genes}) != len(genes):
            raise ValueError(f"gene names must be unique, got {[g.name for g in genes]}")
        tournament_size = check_integer("tournament_size", tournament_size, 1)
        population_size = check_integer(
            "population_size",
            population_size,
            max(2, tournament_size),
            f"an integer >= 2 and >= tournament_size ({tournament_size})",
        )
        generations = check_integer("generations", generations, 0)
        termination_generations = check_integer("termination_generations", termination_generations, 0)
        batch = check_integer("batch", batch, 1)
        minimise = check_flag("minimise", minimise)
        if threshold is not None:
            threshold = check_real("threshold", threshold, "a finite number or None", finite=True)
        if seed is not None:
            # numpy's own refusal of a negative seed names no parameter
            seed = check_integer("seed", seed, 0, "an integer >= 0, or None for a random one")
        self.genes = genes
        self.population_size = population_size
        self.generations = generations
        self.minimise = minimise
        self.tournament_size = tournament_size
        self.threshold = threshold
        self.termination_generations = termination_generations
        self.batch = batch
        self.seed = int(np.random.SeedSequence().entropy % 2**63) if seed is None else seed
        self.reset()

    def reset(self) -> None:
        """Forget every candidate and fitness: back to the state of a new GA with the same settings and seed."""
        self._rng = np.random.default_rng(self.seed)
        self.candidates: list[Candidate] = []
        self.population: list[Candidate] = []  # one Candidate per slot
        self.generation = 0  # generations applied so far
        self.stats: list[dict[str, float]] = []  # per generation: best, mean, std of the population
        self.stop_reason: str | None = None
        self._round: _Round | None = None
        self._since_improvement = 0
        self._requests: list[Candidate] = []  # pruned candidates whose true fitness the round needs, not handed out yet
        self._completing: set[int] = set()  # those handed out, not told yet

    # ---- settings ----------------------------------------------------------------------------------

    def settings(self) -> dict[str, Any]:
        """Everything that determines the run (for the checkpoint's compatibility check)."""
        return dict(
            genes=[g.to_dict() for g in self.genes],
            population_size=self.population_size,
            generations=self.generations,
            minimise=self.minimise,
            tournament_size=self.tournament_size,
            threshold=self.threshold,
            termination_generations=self.termination_generations,
            batch=self.batch,
            seed=self.seed,
        )

    @classmethod
    def from_settings(cls, settings: dict[str, Any]) -> GEGA:
        """A new GA with the settings of :meth:`settings`."""
        settings = dict(settings)
        genes = [Gene(**g) for g in settings.pop("genes")]
        return cls(genes, **settings)

    # ---- fitness order -----------------------------------------------------------------------------

    @property
    def worst_fitness(self) -> float:
        """The fitness given to a genome whose evaluation failed."""
        return math.inf if self.minimise else -math.inf

    def is_better(self, a: float, b: float) -> bool:
        """Whether fitness ``a`` is strictly better than ``b``."""
        return a < b if self.minimise else a > b

    def bound_settles(self, bound: float, stop_at: float | None) -> bool:
        """
        Whether a bound settles a child's rejection: a genome whose true fitness is no better than
        ``bound`` surely fails to beat ``stop_at``, so for that decision the bound is as good as the
        true fitness (a tie settles it too: a child must be strictly better to be accepted).

        :param bound: a value the genome's true fitness is no better than
        :param stop_at: the fitness the genome must beat to be accepted (a :attr:`Candidate.stop_at`);
            None settles nothing
        :return: True when ``stop_at`` is given and ``bound`` is no better than it
        """
        return stop_at is not None and not self.is_better(bound, stop_at)

    def _worse_slot(self, parents: tuple[int, int]) -> int:
        """The slot of the worse parent (the second on a tie): the one a child replaces."""
        first, second = parents
        return first if self.is_better(self.population[second].fitness, self.population[first].fitness) else second  # type: ignore[arg-type]

    def _best_slot(self, slots: Sequence[int]) -> int:
        best = slots[0]
        for slot in slots[1:]:
            if self.is_better(self.population[slot].fitness, self.population[best].fitness):  # type: ignore[arg-type]
                best = slot
        return best

    @property
    def best(self) -> Candidate:
        """The best member of the current population."""
        return self.population[self._best_slot(range(self.population_size))]  # type: ignore[arg-type]

    def genome(self, candidate: Candidate) -> dict[str, float]:
        """The genome as the fitness sees it: gene name -> value."""
        return {g.name: float(v) for g, v in zip(self.genes, candidate.values, strict=True)}

    # ---- ask / tell --------------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """True when the run has stopped (all generations, or the termination rule)."""
        return self.stop_reason is not None

    def ask(self) -> list[Candidate]:
        """
        The candidates to evaluate now: the initial population first, then a round of ``batch``
        children. Children the memory skips are not returned (their fitness is already known).
        A candidate returned with ``pruned`` True is a past one whose true fitness the round needs
        (the memory reuses it for a decision its bound does not settle): evaluate it in full.
        Returns [] while candidates handed out earlier wait for their fitness, and when done.
        """
        if self.done:
            return []
        if self._requests:
            return self._hand_out_requests()
        if self._completing or any(c.fitness is None for c in self.candidates):
            return []
        if not self.population:
            if self.candidates:  # the initial population was told: it becomes the population
                return []
            for _ in range(self.population_size):
                values = np.array([g.draw_initial(self._rng) for g in self.genes])
                self.candidates.append(Candidate(len(self.candidates), 0, values))
            return list(self.candidates)
        self._round = _Round()
        for _ in range(min(self.batch, self.generations - self.generation)):
            self._round.children.append(self._breed())
        to_evaluate = [c for c in self._round.children if c.evaluated]
        self._complete_round_if_ready()
        return to_evaluate + self._hand_out_requests()

    def _hand_out_requests(self) -> list[Candidate]:
        requests, self._requests = self._requests, []
        return requests

    def tell(self, index: int, fitness: float, pruned: bool = False) -> None:
        """
        Give the fitness of a candidate handed out by :meth:`ask`.

        :param index: the candidate's ``index``
        :param fitness: its fitness, or a bound when ``pruned``; a value that is not finite (NaN,
            +-inf: a failed evaluation) counts as the worst, whichever way the GA optimises
        :param pruned: ``fitness`` is a bound that the true fitness is no better than, and that is
            itself no better than the candidate's ``stop_at`` (not for a candidate asked again
            with ``pruned`` True: that one needs its true fitness)
        """
        # a negative index would silently tell a candidate counted from the end
        if not is_integer(index) or not 0 <= index < len(self.candidates):
            raise ValueError(
                f"index must be the index of a candidate handed out (0 to {len(self.candidates) - 1}), got {index!r}"
            )
        index = int(index)
        fitness = float(check_real("fitness", fitness))
        pruned = check_flag("pruned", pruned)
        candidate = self.candidates[index]
        if index in self._completing:
            if pruned:
                raise ValueError(f"candidate {index} was asked for its true fitness, not a bound")
            self._completing.discard(index)
        elif candidate.fitness is not None:
            raise ValueError(f"candidate {index} already has a fitness")
        if pruned and (candidate.stop_at is None or math.isnan(fitness) or self.is_better(fitness, candidate.stop_at)):
            raise ValueError(
                f"candidate {index}: a pruned fitness must be a bound no better than its stop_at "
                f"({candidate.stop_at!r}), got {fitness!r}"
            )
        candidate.fitness = fitness if math.isfinite(fitness) else self.worst_fitness
        candidate.pruned = pruned
        if not self.population and all(c.fitness is not None for c in self.candidates):
            self.population = list(self.candidates)
            self._record_generation(improved=True)
            if self.generations == 0:
                self.stop_reason = "generations"
        self._complete_round_if_ready()

    # ---- breeding ----------------------------------------------------------------------------------

    def _tournament(self, slots: list[int]) -> int:
        drawn = self._rng.choice(len(slots), size=min(self.tournament_size, len(slots)), replace=False)
        return self._best_slot([slots[i] for i in drawn])

    def _breed(self) -> Candidate:
        rng = self._rng
        first = self._tournament(list(range(self.population_size)))
        second = self._tournament([s for s in range(self.population_size) if s != first])
        a, b = self.population[first].values, self.population[second].values
        while True:
            child = np.where(rng.random(len(self.genes)) < 0.5, a, b)
            mutate = rng.random(len(self.genes)) < np.array([g.mutation_probability for g in self.genes])
            if not mutate.any():
                mutate[rng.integers(len(self.genes))] = True
            child = np.array(
                [g.mutate(v, rng) if m else v for g, v, m in zip(self.genes, child, mutate, strict=True)], dtype=float
            )
            # a clipped gaussian step can land back on the parent's value: breed again
            if not (np.array_equal(child, a) or np.array_equal(child, b)):
                break
        generation = self.generation + len(self._round.children) + 1 if self._round else self.generation + 1
        # the worse parent's fitness now: children applied before this one in the round can only
        # make the slots better, so beating it is necessary whenever this child is applied
        stop_at = float(self.population[self._worse_slot((first, second))].fitness)  # type: ignore[arg-type]
        candidate = Candidate(len(self.candidates), generation, child, parents=(first, second))
        candidate.stop_at = stop_at if math.isfinite(stop_at) else None
        candidate.reused_from = self._remembered(child)
        self.candidates.append(candidate)
        return candidate

    def _remembered(self, values: np.ndarray) -> int | None:
        """The first past candidate within every gene's tolerance of ``values``, if any."""
        tolerance = np.array([g.tolerance for g in self.genes])
        for past in self.candidates:
            if past.evaluated and np.all(np.abs(past.values - values) <= tolerance):
                return past.index
        return None

    # ---- replacement and termination ---------------------------------------------------------------

    def _complete_round_if_ready(self) -> None:
        round_ = self._round
        if round_ is None or self._completing or any(c.fitness is None for c in round_.children if c.evaluated):
            return
        for child in round_.children:
            source = self.candidates[child.reused_from] if child.reused_from is not None else None
            # a bound that does not settle this decision: the unpruned run would reuse the true
            # fitness here, which may decide otherwise, so ask for it
            if (
                source is not None
                and source.pruned
                and source.index not in self._completing
                and not self.bound_settles(source.fitness, child.stop_at)  # type: ignore[arg-type]
            ):
                self._completing.add(source.index)
                self._requests.append(source)
        if self._completing:
            return
        for child in round_.children:
            if child.reused_from is not None:
                source = self.candidates[child.reused_from]
                child.fitness, child.pruned = source.fitness, source.pruned
        self._round = None
        for child in round_.children:
            if self.done:
                break
            self._apply(child)

    def _apply(self, child: Candidate) -> None:
        assert child.parents is not None and child.fitness is not None
        self.generation += 1
        best_before = self.best.fitness
        worse = self._worse_slot(child.parents)
        # elitist replacement: the child takes the worse parent's slot only if it is better than it
        # (a pruned child never is: its bound is no better than stop_at, which the slot's fitness is no worse than)
        child.accepted = self.is_better(child.fitness, self.population[worse].fitness)  # type: ignore[arg-type]
        if child.accepted:
            self.population[worse] = child
        self._record_generation(improved=self.is_better(self.best.fitness, best_before))  # type: ignore[arg-type]
        if self.generation >= self.generations:
            self.stop_reason = "generations"
        elif (
            self.threshold is not None
            and not self.is_better(self.threshold, self.best.fitness)  # type: ignore[arg-type]
            and self._since_improvement >= self.termination_generations
        ):
            self.stop_reason = "threshold"

    def _record_generation(self, improved: bool) -> None:
        self._since_improvement = 0 if improved else self._since_improvement + 1
        fitness = np.array([m.fitness for m in self.population], dtype=float)
        finite = fitness[np.isfinite(fitness)]
        self.stats.append(
            dict(
                generation=self.generation,
                best=float(self.best.fitness),  # type: ignore[arg-type]
                mean=float(finite.mean()) if finite.size else float("nan"),
                std=float(finite.std()) if finite.size else float("nan"),
                failed=int(fitness.size - finite.size),
            )
        )
