"""gega's arguments: numpy's integers and flags are accepted where Python's are; anything else is a ValueError naming it."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import gega
from gega import GEGA, FitnessByApproximation, Gene


def genes() -> list[Gene]:
    return [Gene("x", -1.0, 1.0, mutation="gaussian", sigma=0.3), Gene("y", -1.0, 1.0)]


def sphere(genome: dict[str, float]) -> float:
    return genome["x"] ** 2 + genome["y"] ** 2


def in_process(fitness):
    """The fitness as a local function: not picklable, so that ``workers=1`` runs it here, with no worker process to start."""

    def local(*args):
        return fitness(*args)

    return local


def mean_run(genome: dict[str, float], seed: int) -> float:
    return sphere(genome)


def mean(results: list) -> float:
    return float(np.mean(results))


def test_numpy_integers_make_the_same_study_as_python_integers():
    settings = dict(population_size=4, generations=3, tournament_size=2, termination_generations=1, batch=2, seed=7)
    as_numpy = {name: np.int64(value) for name, value in settings.items()} | dict(tournament_size=np.int32(2))
    python = gega.run(GEGA(genes(), threshold=0.5, **settings), in_process(sphere), verbose=0)
    numpy = gega.run(GEGA(genes(), minimise=np.True_, threshold=np.float32(0.5), **as_numpy), in_process(sphere), verbose=0)
    assert numpy.settings == python.settings
    assert [e["genome"] for e in numpy.evaluations] == [e["genome"] for e in python.evaluations]
    # kept as Python's: the settings go to JSON (the checkpoint, Result.save) as they are
    assert all(type(numpy.settings[name]) is int for name in settings)
    json.dumps(numpy.settings)


def test_numpy_numbers_elsewhere_in_the_api(tmp_path):
    gene = Gene("x", np.int64(0), np.float32(2.0), mutation_probability=np.float64(1.0), tolerance=np.int64(0))
    assert (type(gene.low), type(gene.high), type(gene.tolerance)) == (int, float, int)
    fitness = FitnessByApproximation(in_process(mean_run), mean, repeats=np.int64(2), prunable=np.False_)
    assert fitness.repeats == 2 and type(fitness.repeats) is int and fitness.prunable is False
    ga = GEGA([gene, Gene("y", -1.0, 1.0)], population_size=np.int64(3), generations=np.int64(2), tournament_size=2, seed=1)
    result = gega.run(ga, fitness, workers=np.int64(1), checkpoint=tmp_path / "c.jsonl", prune=np.True_, verbose=0)
    assert len(result.evaluations) == 5
    assert gega.load_result(tmp_path / "c.jsonl").evaluations == result.evaluations
    # a timeout in numpy's integers, with an executor (no worker process to start)
    with ThreadPoolExecutor(1) as executor:
        ga = GEGA(genes(), population_size=4, generations=0, seed=0)
        result = gega.run(ga, fitness, executor=executor, workers=1, timeout=np.int64(60), verbose=0)
    assert all(not e["errors"] for e in result.evaluations)


@pytest.mark.parametrize("minimise", ["no", "False", 0, 1, None, [True]])
def test_minimise_is_a_bool(minimise):
    with pytest.raises(ValueError, match="minimise must be True or False, got"):
        GEGA(genes(), minimise=minimise)


def test_minimise_false_maximises():
    ga = GEGA(genes(), population_size=4, generations=0, minimise=np.False_, seed=0)
    assert ga.minimise is False and ga.worst_fitness == -np.inf


@pytest.mark.parametrize("seed", [-1, np.int64(-3), 1.5, "1", True, np.bool_(True)])
def test_a_bad_seed_is_refused_naming_seed(seed):
    with pytest.raises(ValueError, match=r"seed must be an integer >= 0, or None for a random one, got"):
        GEGA(genes(), seed=seed)


@pytest.mark.parametrize(
    "name, value",
    [
        ("population_size", 4.0),
        ("population_size", True),
        ("generations", "3"),
        ("generations", np.float64(3.0)),
        ("tournament_size", False),
        ("termination_generations", 1.5),
        ("batch", True),
    ],
)
def test_a_ga_integer_that_is_no_integer_is_refused(name, value):
    with pytest.raises(ValueError, match=f"{name} must be an integer"):
        GEGA(genes(), **{name: value})


@pytest.mark.parametrize("threshold", ["1", True, np.nan])
def test_a_bad_threshold_is_refused(threshold):
    with pytest.raises(ValueError, match="threshold must be a finite number or None"):
        GEGA(genes(), threshold=threshold)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(low=True), "low must be a finite number"),
        (dict(high="1"), "high must be a finite number"),
        (dict(mutation_probability="0.5"), r"mutation_probability must be a number in \[0, 1\]"),
        (dict(mutation_probability=None), r"mutation_probability must be a number in \[0, 1\]"),
        (dict(tolerance="0"), "tolerance must be a number >= 0"),
        (dict(mutation="gaussian", sigma="0.1"), "sigma must be a number > 0"),
        (dict(init_low="0"), r"init_low must be a number in \[low, high\]"),
    ],
)
def test_a_gene_number_that_is_no_number_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=f"gene 'g': {match}"):
        Gene("g", **{"low": 0.0, "high": 1.0, **kwargs})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(repeats=2.0), "repeats must be an integer >= 1"),
        (dict(repeats=True), "repeats must be an integer >= 1"),
        (dict(prunable="yes"), "prunable must be True or False"),
        (dict(prunable=True, shares_bounds=1), "shares_bounds must be True or False"),
    ],
)
def test_bad_fitness_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FitnessByApproximation(mean_run, mean, **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(workers=2.0), "workers must be an integer >= 1"),
        (dict(workers=True), "workers must be an integer >= 1"),
        (dict(prune="no"), "prune must be True or False"),
        (dict(share_bounds="no"), "share_bounds must be True or False"),
        (dict(resume="no", checkpoint=None), "resume must be True or False"),
    ],
)
def test_bad_run_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gega.run(GEGA(genes(), population_size=4, generations=1, seed=0), in_process(sphere), verbose=0, **kwargs)


@pytest.mark.parametrize(
    "index, match", [(-1, "index must be the index of a candidate"), (4, "index must be"), (1.0, "index")]
)
def test_tell_refuses_an_index_of_no_candidate(index, match):
    ga = GEGA(genes(), population_size=4, generations=1, seed=0)
    ga.ask()
    with pytest.raises(ValueError, match=match):
        ga.tell(index, 1.0)
    assert all(c.fitness is None for c in ga.candidates)  # the last one was not told instead
    ga.tell(np.int64(3), 1.0)
    assert ga.candidates[3].fitness == 1.0


@pytest.mark.parametrize(
    "kwargs, match", [(dict(fitness="1.0"), "fitness must be a number"), (dict(pruned="no"), "pruned must be")]
)
def test_tell_refuses_a_fitness_or_flag_of_another_type(kwargs, match):
    ga = GEGA(genes(), population_size=4, generations=1, seed=0)
    ga.ask()
    with pytest.raises(ValueError, match=match):
        ga.tell(0, **{"fitness": 1.0, **kwargs})
    assert ga.candidates[0].fitness is None
