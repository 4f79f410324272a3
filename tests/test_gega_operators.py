"""GEGA's genes and operators: mutation distributions, crossover, the forced mutation, the memory."""

import math

import numpy as np
import pytest

import gega
from gega import GEGA, Gene


def test_log_mutation_is_log_uniform():
    """Each decade of [1e-6, 1e-1] gets about a fifth of the draws (a chi-square test)."""
    gene = Gene("lr", 1e-6, 1e-1, mutation="log")
    rng = np.random.default_rng(0)
    draws = np.array([gene.mutate(1e-3, rng) for _ in range(20_000)])
    assert draws.min() >= 1e-6 and draws.max() <= 1e-1
    counts, _ = np.histogram(np.log10(draws), bins=5, range=(-6, -1))
    expected = len(draws) / 5
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 18.5  # the 0.999 quantile of chi-square with 4 degrees of freedom
    # a linear draw in the same bounds puts ~90% of its mass in the top decade: the test tells them apart
    linear = Gene("lr", 1e-6, 1e-1)
    assert np.mean([linear.mutate(0.0, rng) > 1e-2 for _ in range(2000)]) > 0.85


def test_initial_log_gene_is_log_uniform():
    gene = Gene("lr", 1e-6, 1e-1, mutation="log", init_low=1e-5, init_high=1e-3)
    rng = np.random.default_rng(1)
    draws = np.log10([gene.draw_initial(rng) for _ in range(10_000)])
    assert draws.min() >= -5 and draws.max() <= -3
    assert abs(np.mean(draws < -4) - 0.5) < 0.03


def test_gaussian_stays_in_bounds():
    gene = Gene("x", 0.0, 1.0, mutation="gaussian", sigma=2.0)
    rng = np.random.default_rng(2)
    draws = np.array([gene.mutate(v, rng) for v in rng.uniform(0, 1, 5000)])
    assert draws.min() >= 0.0 and draws.max() <= 1.0
    small = Gene("x", -10.0, 10.0, mutation="gaussian", sigma=0.1)
    steps = np.array([small.mutate(0.0, rng) for _ in range(5000)])
    assert abs(steps.std() - 0.1) < 0.01


def make_ga(genes=None, **kwargs):
    genes = genes or [Gene(f"x{i}", -1.0, 1.0, mutation_probability=0.0) for i in range(6)]
    return GEGA(genes, **{"population_size": 6, "generations": 50, "seed": 0, **kwargs})


def evaluate_initial(ga, fitness=lambda v: float(np.sum(v**2))):
    for c in ga.ask():
        ga.tell(c.index, fitness(c.values))


def test_crossover_takes_each_gene_from_a_parent_and_one_mutation_is_forced():
    """Mutation probability 0: every child gene comes from a parent except exactly one, mutated."""
    ga = make_ga(generations=300)
    evaluate_initial(ga)
    from_first = differing = 0
    while not ga.done:
        (child,) = ga.ask()
        a, b = (ga.population[s].values for s in child.parents)
        inherited = (child.values == a) | (child.values == b)
        assert inherited.sum() == 5
        # uniform crossover: where the parents differ, the first one gives the gene half of the time
        from_first += np.sum(inherited & (a != b) & (child.values == a))
        differing += np.sum(inherited & (a != b))
        ga.tell(child.index, float(np.sum(child.values**2)))
    assert differing > 100 and abs(from_first / differing - 0.5) < 0.1


def test_child_always_differs_from_its_parents():
    """A gaussian gene clipped at a bound can land on its parent's value: the child is bred again."""
    genes = [Gene("x", 0.0, 1.0, mutation="gaussian", sigma=5.0, mutation_probability=1.0)]
    ga = GEGA(genes, population_size=4, generations=300, tournament_size=2, seed=3)
    for c in ga.ask():
        ga.tell(c.index, 0.0)
    while not ga.done:
        (child,) = ga.ask() or [None]
        if child is None:
            continue
        parents = [ga.population[s].values for s in child.parents]
        assert not any(np.array_equal(child.values, p) for p in parents)
        ga.tell(child.index, -float(child.values[0]))  # larger is better: the population crowds at 1.0
    assert any(m.values[0] in (0.0, 1.0) for m in ga.population)


def test_memory_skips_within_tolerance_and_only_then():
    genes = [Gene("x", 0.0, 1.0, tolerance=0.05), Gene("y", 0.0, 1.0, tolerance=0.05)]
    ga = GEGA(genes, population_size=4, generations=400, tournament_size=2, seed=4)
    evaluations = 0
    for c in ga.ask():
        ga.tell(c.index, float(c.values.sum()))
        evaluations += 1
    while not ga.done:
        for c in ga.ask():
            ga.tell(c.index, float(c.values.sum()))
            evaluations += 1
    evaluated = [c for c in ga.candidates if c.evaluated]
    reused = [c for c in ga.candidates if not c.evaluated]
    assert evaluations == len(evaluated) and len(reused) > 0
    for c in reused:
        past = ga.candidates[c.reused_from]
        assert past.index < c.index and past.evaluated
        assert np.all(np.abs(past.values - c.values) <= 0.05)
        assert c.fitness == past.fitness
    for c in evaluated:
        earlier = [p for p in evaluated if p.index < c.index]
        assert not any(np.all(np.abs(p.values - c.values) <= 0.05) for p in earlier)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(low=1.0, high=1.0), "low must be < high"),
        (dict(low=2.0, high=1.0), "low must be < high"),
        (dict(low=0.0, high=1.0, mutation="log"), "log gene needs low > 0"),
        (dict(low=0.0, high=1.0, mutation="cubic"), "mutation must be one of"),
        (dict(low=0.0, high=1.0, mutation_probability=-0.1), "mutation_probability"),
        (dict(low=0.0, high=1.0, tolerance=-1e-6), "tolerance"),
        (dict(low=0.0, high=1.0, mutation="gaussian"), "sigma > 0"),
        (dict(low=0.0, high=1.0, sigma=0.1), "only for gaussian"),
        (dict(low=0.0, high=1.0, init_low=0.5, init_high=2.0), "initial range"),
        (dict(low=0.0, high=math.inf), "finite"),
    ],
)
def test_bad_genes(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Gene("g", **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(population_size=3, tournament_size=4), "population_size"),
        (dict(population_size=1, tournament_size=1), "population_size"),
        (dict(tournament_size=0), "tournament_size"),
        (dict(generations=-1), "generations"),
        (dict(batch=0), "batch"),
        (dict(termination_generations=-2), "termination_generations"),
    ],
)
def test_bad_ga_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GEGA([Gene("x", 0, 1)], **kwargs)
    with pytest.raises(ValueError, match="unique"):
        GEGA([Gene("x", 0, 1), Gene("x", 0, 2)])


def test_run_seed_differs_per_candidate_and_repeat():
    seeds = {gega.run_seed(7, c, r) for c in range(50) for r in range(3)}
    assert len(seeds) == 150
    assert gega.run_seed(7, 3, 1) == gega.run_seed(7, 3, 1) != gega.run_seed(8, 3, 1)
