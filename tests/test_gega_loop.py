"""GEGA's loop: replacement, budget, termination, quality against random search, failures."""

import numpy as np
import pytest
from gega_problems import box_genes, dying, failing, rastrigin, rosenbrock

import gega
from gega import GEGA, Gene


def drive(ga, fitness):
    """The ask/tell loop, with no driver."""
    calls = 0
    while not ga.done:
        for c in ga.ask():
            ga.tell(c.index, fitness(ga.genome(c)))
            calls += 1
    return calls


@pytest.mark.parametrize("minimise", [True, False])
def test_replacement_is_elitist(minimise):
    """A child replaces the worse parent only when better than it; the population never gets worse."""
    ga = GEGA(box_genes(3, -2, 2, sigma=0.5), population_size=8, generations=300, minimise=minimise, seed=1)
    sign = 1 if minimise else -1
    for c in ga.ask():
        ga.tell(c.index, sign * rosenbrock(ga.genome(c)))
    replaced = 0
    while not ga.done:
        before = [m.index for m in ga.population]
        fitness_before = sorted((m.fitness for m in ga.population), reverse=not minimise)
        (child,) = ga.ask()
        p1, p2 = child.parents
        assert p1 != p2
        f1, f2 = ga.population[p1].fitness, ga.population[p2].fitness
        ga.tell(child.index, sign * rosenbrock(ga.genome(child)))
        after = [m.index for m in ga.population]
        worse = p2 if ga.is_better(f1, f2) or f1 == f2 else p1
        if ga.is_better(child.fitness, ga.candidates[before[worse]].fitness):
            assert after == [*before[:worse], child.index, *before[worse + 1 :]]
            replaced += 1
        else:
            assert after == before
        fitness_after = sorted((m.fitness for m in ga.population), reverse=not minimise)
        # member by member (sorted), the population is at least as good as before
        assert all(not ga.is_better(b, a) for a, b in zip(fitness_after, fitness_before, strict=True))
    assert replaced > 10
    best = [s["best"] for s in ga.stats]
    assert all(not ga.is_better(best[i], best[i + 1]) for i in range(len(best) - 1))


def test_budget_and_stats():
    ga = GEGA(box_genes(2, -2, 2), population_size=8, generations=40, seed=0)
    calls = drive(ga, rosenbrock)
    assert calls == 8 + 40 == len(ga.candidates)
    assert ga.stop_reason == "generations" and ga.generation == 40
    assert [s["generation"] for s in ga.stats] == list(range(41))
    fitness = np.array([m.fitness for m in ga.population])
    assert ga.stats[-1]["best"] == fitness.min()
    assert ga.stats[-1]["mean"] == pytest.approx(fitness.mean())
    assert ga.stats[-1]["std"] == pytest.approx(fitness.std())


def test_termination_needs_threshold_and_stagnation():
    # x in [0, 1], fitness x: the threshold 0.5 is reached at once by some initial member
    genes = [Gene("x", 0.0, 1.0, mutation_probability=1.0)]
    ga = GEGA(genes, population_size=8, generations=500, threshold=0.5, termination_generations=30, seed=2)
    drive(ga, lambda g: g["x"])
    assert ga.stop_reason == "threshold" and ga.generation < 500
    # it stopped exactly when 30 generations had passed without the best improving
    best = [s["best"] for s in ga.stats]
    assert best[-1] <= 0.5
    assert all(b == best[-1] for b in best[-31:]) and best[-32] > best[-1]
    # an unreachable threshold: all generations run
    never = GEGA(genes, population_size=8, generations=60, threshold=-1.0, termination_generations=0, seed=2)
    drive(never, lambda g: g["x"])
    assert never.stop_reason == "generations" and never.generation == 60
    # maximising: the threshold is reached from below
    up = GEGA(genes, population_size=8, generations=500, minimise=False, threshold=0.9, termination_generations=5, seed=2)
    drive(up, lambda g: g["x"])
    assert up.stop_reason == "threshold" and up.best.fitness >= 0.9


def random_search(genes, fitness, budget, seed):
    rng = np.random.default_rng(seed)
    return min(fitness({g.name: g.draw_initial(rng) for g in genes}) for _ in range(budget))


@pytest.mark.parametrize(
    "problem, genes",
    [(rosenbrock, box_genes(4, -2.0, 2.0, sigma=0.3)), (rastrigin, box_genes(4, -5.12, 5.12, sigma=0.5))],
)
def test_beats_random_search(problem, genes):
    """Same budget (8 + 400 evaluations), median over 10 seeds."""
    ga_best, rs_best = [], []
    for seed in range(10):
        ga = GEGA(genes, population_size=8, generations=400, seed=seed)
        drive(ga, problem)
        ga_best.append(ga.best.fitness)
        rs_best.append(random_search(genes, problem, 408, seed))
    assert np.median(ga_best) < np.median(rs_best), (np.median(ga_best), np.median(rs_best))


def test_batch_applies_children_in_order():
    ga = GEGA(box_genes(2, -2, 2), population_size=8, generations=30, batch=4, seed=5)
    rounds = []
    while not ga.done:
        asked = ga.ask()
        rounds.append(len(asked))
        for c in reversed(asked):  # the order of tell does not matter
            ga.tell(c.index, rosenbrock(ga.genome(c)))
    assert rounds == [8, 4, 4, 4, 4, 4, 4, 4, 2]
    assert ga.generation == 30 and len(ga.stats) == 31


def test_failing_fitness_gets_the_worst_value():
    ga = GEGA(box_genes(2, 0.0, 1.0), population_size=6, generations=20, seed=0)
    result = gega.run(ga, failing, verbose=0)
    failed = [e for e in result.evaluations if e["errors"]]
    assert failed and all(e["genome"]["x0"] > 0.5 and e["fitness"] == np.inf for e in failed)
    assert "fitness failed on purpose" in failed[0]["errors"][0]
    assert all(e["fitness"] < np.inf for e in result.evaluations if e["genome"]["x0"] <= 0.5)
    assert result.best_fitness < np.inf and result.stop_reason == "generations"


def test_dying_worker_does_not_lose_the_run(tmp_path):
    ga = GEGA(box_genes(2, 0.0, 1.0), population_size=6, generations=6, seed=0)
    result = gega.run(ga, dying, workers=2, checkpoint=tmp_path / "c.jsonl", verbose=0)
    died = [e for e in result.evaluations if e["errors"]]
    assert died and all(e["genome"]["x0"] > 0.8 and "died" in e["errors"][0] for e in died)
    assert all(e["fitness"] < np.inf for e in result.evaluations if e["genome"]["x0"] <= 0.8)
    assert len(result.evaluations) == 12 and result.stop_reason == "generations"


def test_progress_bar_only_when_verbose(capsys):
    gega.run(GEGA(box_genes(2, -2, 2), population_size=4, generations=10, seed=0), rosenbrock, verbose=1)
    shown = capsys.readouterr().err
    assert "GEGA generations" in shown and "10/10" in shown and "best=" in shown
    gega.run(GEGA(box_genes(2, -2, 2), population_size=4, generations=10, seed=0), rosenbrock, verbose=0)
    assert capsys.readouterr().err == ""


def test_failing_combine_is_recorded(tmp_path):
    def explode(results):
        raise ValueError("cannot combine")

    from gega_problems import noisy_run

    fitness = gega.FitnessByApproximation(noisy_run, explode, repeats=2)
    ga = GEGA(box_genes(2, -1, 1), population_size=4, generations=2, seed=0)
    result = gega.run(ga, fitness, checkpoint=tmp_path / "c.jsonl", verbose=0)
    assert all(e["fitness"] == np.inf and "combine: ValueError: cannot combine" in e["errors"] for e in result.evaluations)
    assert [len(e["results"]) for e in result.evaluations] == [2] * 6
    assert gega.load_result(tmp_path / "c.jsonl").evaluations == result.evaluations


def test_metadata_is_checked_on_resume(tmp_path):
    def study(metadata, resume):
        ga = GEGA(box_genes(2, -1, 1), population_size=4, generations=2, seed=0)
        return gega.run(ga, rosenbrock, checkpoint=tmp_path / "m.jsonl", resume=resume, metadata=metadata, verbose=0)

    first = study({"env": "A", "episodes": 3}, resume=False)
    assert study({"env": "A", "episodes": 3}, resume=True).evaluations == first.evaluations
    with pytest.raises(gega.CheckpointMismatchError, match="metadata"):
        study({"env": "B", "episodes": 3}, resume=True)
