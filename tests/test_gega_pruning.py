"""Exact pruning: the same study with and without it, the memory of pruned genomes, workers, resume, the fallback."""

import json

import numpy as np
import pytest
from gega_problems import (
    CURVE_EPISODES,
    CURVE_REPEATS,
    box_genes,
    curve_fitness,
    curve_genes,
    curve_returns,
    curve_run,
    curve_study,
    overshooting_run,
    rosenbrock,
)

import gega
from gega import GEGA


def trajectory(result):
    """Everything the GA decided, and its statistics: what pruning must leave as it is."""
    candidates = [
        (e["index"], e["generation"], e["genome"], e["parents"], e["reused_from"], e["stop_at"], e["accepted"], e["seeds"])
        for e in result.evaluations
    ]
    return dict(
        candidates=candidates,
        generations=result.generations,
        population=result.population,
        best=(result.best_genome, result.best_fitness),
        stop_reason=result.stop_reason,
    )


def without_wall_time(result):
    return [{k: v for k, v in e.items() if k != "wall_time"} for e in result.evaluations]


def records(checkpoint):
    return [json.loads(line) for line in checkpoint.read_text().splitlines()[1:]]


def episodes_run(checkpoint):
    """Every episode the runs went through, those of runs superseded later included."""
    return sum(len(r["result"]) for r in records(checkpoint) if r["type"] == "run")


def check_against_unpruned(pruned, full):
    """Same trajectory; a pruned genome's fitness is a bound of its true one that settles its decision."""
    assert trajectory(pruned) == trajectory(full)
    for p, f in zip(pruned.evaluations, full.evaluations, strict=True):
        assert not f["pruned"]
        if p["pruned"]:
            assert p["stop_at"] <= p["fitness"] <= f["fitness"] and p["accepted"] is False
            assert all(len(r) <= len(g) for r, g in zip(p["results"], f["results"], strict=True))
        else:
            assert p["fitness"] == f["fitness"] and p["results"] == f["results"]


@pytest.mark.parametrize("seed", [3, 5])
def test_pruning_changes_nothing_but_the_work(tmp_path, seed):
    full = curve_study(prune=False, seed=seed, checkpoint=tmp_path / "full.jsonl")
    pruned = curve_study(prune=True, seed=seed, checkpoint=tmp_path / "pruned.jsonl")
    check_against_unpruned(pruned, full)
    assert pruned.n_pruned >= 10 and full.n_pruned == 0
    assert sum(e["accepted"] for e in full.evaluations if e["accepted"] is not None) >= 10
    # the episodes not run are the saving: a fifth of them at least on this problem
    assert episodes_run(tmp_path / "pruned.jsonl") < 0.8 * episodes_run(tmp_path / "full.jsonl")
    # a pruned run stopped as soon as its own partial sum proved the bound, not earlier, not later
    cut_short = [
        (partial, e["stop_at"]) for e in pruned.evaluations for partial in e["results"] if len(partial) < CURVE_EPISODES
    ]
    assert len(cut_short) >= pruned.n_pruned
    for partial, stop_at in cut_short:
        assert -sum(partial) / CURVE_REPEATS >= stop_at > -sum(partial[:-1]) / CURVE_REPEATS


def test_memory_of_a_pruned_genome():
    """
    A coarse tolerance makes children reuse pruned genomes: a bound that settles the new decision is
    reused as it is; one that does not makes the GA ask for the genome's true fitness (here a child
    that is then accepted, which its bound alone would have accepted with a wrong fitness).
    """
    settings = dict(seed=7, tolerance=0.5, tour=1)
    full = curve_study(prune=False, **settings)
    pruned = curve_study(prune=True, **settings)
    check_against_unpruned(pruned, full)
    reusing_a_bound = [e for e in pruned.evaluations if e["reused_from"] is not None and e["pruned"]]
    assert reusing_a_bound and all(e["fitness"] >= e["stop_at"] for e in reusing_a_bound)
    # the source of child 17 was pruned (its runs stopped) and then run again in full for it
    child = pruned.evaluations[17]
    source = pruned.evaluations[child["reused_from"]]
    assert child["accepted"] and child["fitness"] < child["stop_at"] and not source["pruned"]
    assert source["fitness"] == child["fitness"] == full.evaluations[source["index"]]["fitness"]


def drive_with_bounds(ga, prune):
    """The ask/tell loop with the weakest bound a pruned child may get: its stop_at itself."""

    def fitness(genome):
        return (genome["x"] - 0.3) ** 2 + genome["y"] ** 2

    asked_again = 0
    while not ga.done:
        for c in ga.ask():
            value = fitness(ga.genome(c))
            if c.pruned:  # asked again: the memory needs its true fitness
                asked_again += 1
                with pytest.raises(ValueError, match="true fitness"):
                    ga.tell(c.index, value, pruned=True)
                ga.tell(c.index, value)
            elif prune and c.stop_at is not None and value >= c.stop_at:
                ga.tell(c.index, c.stop_at, pruned=True)
            else:
                ga.tell(c.index, value)
    return asked_again


def test_memory_of_pruned_genomes_in_the_core():
    def make():
        genes = [gega.Gene(name, 0.0, 1.0, mutation_probability=0.5, tolerance=0.15) for name in ("x", "y")]
        return GEGA(genes, population_size=4, tournament_size=1, generations=40, seed=0)

    full, pruned = make(), make()
    assert drive_with_bounds(full, prune=False) == 0
    assert drive_with_bounds(pruned, prune=True) == 1
    assert [c.accepted for c in pruned.candidates] == [c.accepted for c in full.candidates]
    assert pruned.stats == full.stats and [m.index for m in pruned.population] == [m.index for m in full.population]
    assert sum(c.reused_from is not None and c.pruned for c in pruned.candidates) >= 10  # bounds that settled


def test_tell_refuses_a_bound_that_beats_stop_at():
    ga = GEGA(box_genes(2, -1.0, 1.0), population_size=4, seed=0)
    for c in ga.ask():
        ga.tell(c.index, rosenbrock(ga.genome(c)))
    (child,) = ga.ask()
    assert child.stop_at == max(ga.population[s].fitness for s in child.parents)
    with pytest.raises(ValueError, match="no better than its stop_at"):
        ga.tell(child.index, child.stop_at - 1.0, pruned=True)
    ga.tell(child.index, child.stop_at, pruned=True)  # a tie cannot beat the worse parent: rejected
    assert child.accepted is False and child.index not in [m.index for m in ga.population]


def test_two_workers_identical_to_one():
    one = curve_study(prune=True, batch=3, generations=24)
    two = curve_study(prune=True, batch=3, generations=24, workers=2)
    assert without_wall_time(one) == without_wall_time(two) and one.generations == two.generations
    assert one.n_pruned >= 3
    check_against_unpruned(one, curve_study(prune=False, batch=3, generations=24))


def test_resume_with_pruned_records(tmp_path):
    settings = dict(seed=7, tolerance=0.5, tour=1)
    full = curve_study(checkpoint=tmp_path / "full.jsonl", **settings)
    assert gega.load_result(tmp_path / "full.jsonl") == full
    lines = (tmp_path / "full.jsonl").read_bytes().splitlines(keepends=True)
    kinds = [json.loads(line) for line in lines[1:]]
    # cut just after the pruned fitness of candidate 16, before it is run again for child 17
    first_bound = next(i for i, r in enumerate(kinds) if r["type"] == "fitness" and r["candidate"] == 16) + 2
    for cut in (first_bound, len(lines) // 3, 2 * len(lines) // 3):
        partial = tmp_path / f"cut{cut}.jsonl"
        partial.write_bytes(b"".join(lines[:cut]) + lines[cut][: len(lines[cut]) // 2])
        assert gega.load_result(partial).stop_reason == "incomplete"
        resumed = curve_study(checkpoint=partial, resume=True, **settings)
        assert without_wall_time(resumed) == without_wall_time(full)
        assert resumed.generations == full.generations
    # pruning is not part of the study's settings: resumed without it, pruned records are run again in full
    partial = tmp_path / f"cut{first_bound}.jsonl"
    partial.write_bytes(b"".join(lines[:first_bound]))
    unpruned = curve_study(prune=False, **settings)
    assert without_wall_time(curve_study(prune=False, checkpoint=partial, resume=True, **settings)) == without_wall_time(
        unpruned
    )


def test_bound_that_does_not_hold_turns_pruning_off(tmp_path):
    """A return above B after some runs were pruned: the study is replayed without pruning, exactly."""
    full = curve_study(prune=False, seed=5, run=overshooting_run)
    checkpoint = tmp_path / "c.jsonl"
    fallen_back = curve_study(seed=5, run=overshooting_run, checkpoint=checkpoint)
    assert without_wall_time(fallen_back) == without_wall_time(full) and fallen_back.n_pruned == 0
    written = records(checkpoint)
    off = [i for i, r in enumerate(written) if r["type"] == "pruning_off"]
    assert len(off) == 1 and "above B" in written[off[0]]["reason"]
    assert sum(r["type"] == "run" and r["pruned"] for r in written[: off[0]]) >= 3
    # resumed, it stays off, reruns nothing and gives the same result
    before = checkpoint.read_bytes()
    assert without_wall_time(
        curve_study(seed=5, run=overshooting_run, checkpoint=checkpoint, resume=True)
    ) == without_wall_time(full)
    assert checkpoint.read_bytes() == before
    assert without_wall_time(gega.load_result(checkpoint)) == without_wall_time(full)


def test_any_return_above_b_turns_pruning_off(tmp_path):
    """Even in a run that may not stop (an initial member's): B is then not an upper bound in this study."""
    first = GEGA(curve_genes(), population_size=6, seed=3).ask()[0].values.tolist()

    def returns(genome, seed):
        curve = curve_returns(genome, seed)
        return [*curve[:-1], 0.5] if list(genome.values()) == first else curve

    def run(genome, seed, stop_at=None):
        return curve_run(genome, seed, stop_at, returns=returns)

    result = curve_study(run=run, checkpoint=tmp_path / "c.jsonl")
    kinds = [r["type"] for r in records(tmp_path / "c.jsonl")]
    # the initial population's runs, but the first member's (not recorded: run again without pruning)
    assert kinds.index("pruning_off") == 10 and kinds[:10] == ["run"] * 10
    assert without_wall_time(result) == without_wall_time(curve_study(run=run, prune=False))


def test_combine_breaking_its_contract_turns_pruning_off(tmp_path):
    def lying_combine(results):  # a "bound" better than stop_at: not a bound at all
        return 0.0 if any(isinstance(r, gega.Pruned) for r in results) else curve_fitness(results)

    def study(prune, checkpoint=None):
        ga = GEGA(curve_genes(), population_size=6, generations=20, seed=3)
        fitness = gega.FitnessByApproximation(curve_run, lying_combine, repeats=CURVE_REPEATS, prunable=True)
        return gega.run(ga, fitness, prune=prune, checkpoint=checkpoint, verbose=0)

    assert without_wall_time(study(True, tmp_path / "c.jsonl")) == without_wall_time(study(False))
    reasons = [r["reason"] for r in records(tmp_path / "c.jsonl") if r["type"] == "pruning_off"]
    assert len(reasons) == 1 and "not settled by stop_at" in reasons[0]


def test_not_prunable_fitness_gets_no_stop_at():
    calls = []

    def run(genome, seed, **kwargs):
        calls.append(kwargs)
        return rosenbrock(genome)

    ga = GEGA(box_genes(2, -1.0, 1.0), population_size=4, generations=5, seed=0)
    result = gega.run(ga, gega.FitnessByApproximation(run, np.mean, repeats=1), verbose=0)
    assert calls == [{}] * 9 and result.n_pruned == 0
    assert all(e["stop_at"] is not None for e in result.evaluations[4:])
