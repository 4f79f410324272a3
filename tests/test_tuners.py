"""benchmarks/tuners.py: GEGA and Optuna's tuners on one fitness at an equal budget of environment steps (smoke runs)."""

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))  # the benchmark scripts import as their folder's modules
import tuners

PROBLEM = tuners.smoke_problem()
RUN_STEPS = PROBLEM.episodes * PROBLEM.env_kwargs["max_episode_steps"]  # the most one run can take


@pytest.fixture(scope="module")
def smoke_records(tmp_path_factory):
    output = tmp_path_factory.mktemp("tuners")
    tuners.run_studies(PROBLEM, tuners.ARMS, range(1), output, workers=1)
    return output, {arm: json.loads((output / PROBLEM.name / arm / "seed_0.json").read_text()) for arm in tuners.ARMS}


def test_every_arm_spends_the_budget_and_no_more_than_one_run_beyond(smoke_records):
    _, records = smoke_records
    for arm, record in records.items():
        assert PROBLEM.budget <= record["steps"] < PROBLEM.budget + RUN_STEPS, arm
        assert record["genomes"] >= 1 and record["runs"] >= record["genomes"], arm
        assert record["trajectory"][-1][0] <= record["steps"], arm
        best = [b for _, b in record["trajectory"]]
        assert best == sorted(best, reverse=True), arm  # best so far never gets worse
        assert record["best_fitness"] == min(best), arm
        held = record["held_out"]
        assert held["steps"] == len(tuners.HELD_OUT_SEEDS) * RUN_STEPS and np.isfinite(held["fitness"]), arm


def test_the_steps_counted_are_the_runs_steps(monkeypatch):
    # every run's steps reach the ledger: a study of 3 runs' budget records the steps of the runs it made
    spent = []
    original = tuners._Ledger.ran

    def ran(self, result, seed):
        spent.append(int(result["steps"]))
        original(self, result, seed)

    monkeypatch.setattr(tuners._Ledger, "ran", ran)
    record = tuners.study(replace(PROBLEM, budget=3 * RUN_STEPS), "random", 1)
    assert record["steps"] == sum(spent) and record["runs"] == len(spent) == 3


def test_pruning_buys_more_genomes_for_the_same_steps_and_no_worse_a_best():
    # shared-bound pruning does not change GEGA's trajectory: with the same steps it gets further along it
    # conftest's move-to-target task (returns <= 0, so B = 0; 10-step episodes that vary with the start)
    problem = replace(PROBLEM, env_id="TuningMoveToTarget-v0", env_kwargs={}, episodes=4, budget=1_600)
    pruned, unpruned = tuners.study(problem, "gega", 3), tuners.study(problem, "gega-unpruned", 3)
    assert pruned["genomes"] > unpruned["genomes"]
    assert pruned["best_fitness"] <= unpruned["best_fitness"]
    assert abs(pruned["steps"] - unpruned["steps"]) < 2 * 40


def test_a_rerun_skips_the_finished_studies_and_refuses_another_budget(smoke_records):
    output, _ = smoke_records
    assert tuners.run_studies(PROBLEM, tuners.ARMS, range(1), output) == []
    with pytest.raises(SystemExit, match="a study of another budget"):
        tuners.run_studies(replace(PROBLEM, budget=900), ("tpe",), range(1), output)


def test_the_report_has_a_row_per_arm_and_a_figure(smoke_records):
    output, _ = smoke_records
    text = tuners.report(output)
    for arm in tuners.ARMS:
        assert f"| {arm} | 1 |" in text
    assert (output / f"{PROBLEM.name}.png").stat().st_size > 0
    # the score to beat: the algorithm's own settings on the same held-out seeds
    untuned = json.loads((output / PROBLEM.name / "defaults.json").read_text())
    assert untuned["genome"] == tuners.default_genome(PROBLEM)
    assert untuned["held_out"]["steps"] == len(tuners.HELD_OUT_SEEDS) * RUN_STEPS
    assert f"| untuned (the algorithm's defaults) | - | {untuned['held_out']['fitness']:,.0f} |" in text


def test_the_untuned_genome_is_what_the_algorithm_takes_by_default():
    from sb3_tocla.experiments.paper import TABLE_III

    problems = tuners.problems()
    # on Pendulum-v1: the settings' defaults do not depend on the task (and MuJoCo is the benchmark extra's)
    pendulum = replace(problems["double-pendulum"], env_id="Pendulum-v1")
    assert tuners.default_genome(pendulum) == {  # the streaming recipe's
        "actor_learning_rate": 1.0, "critic_learning_rate": 1.0, "td_lambda": 0.8, "exploration_std": 0.5
    }  # fmt: skip
    for algo in ("TOCLA", "CACLA"):  # the paper's Table III (the means of its tuned values)
        expected = {name: mean for name, (mean, _) in TABLE_III[algo].items()}
        assert tuners.default_genome(problems[f"mountain-car-{algo.lower()}"]) == pytest.approx(expected)


@pytest.mark.parametrize("arm", ["gega", "tpe"])
def test_a_genome_whose_run_raises_fails_and_the_study_goes_on(arm):
    # gamma in [0.5, 1.5]: about half the genomes are refused by the constructor (gamma must be in [0, 1]);
    # GEGA gives them the worst fitness and Optuna a FAIL trial, and the study spends its budget on the rest
    genes = (*PROBLEM.genes, ("gamma", 0.5, 1.5, "linear"))
    record = tuners.study(replace(PROBLEM, genes=genes, budget=6 * RUN_STEPS), arm, 0)
    assert record["failures"], "no genome failed: the test does not test"
    for failure in record["failures"]:
        assert failure["genome"]["gamma"] > 1.0 and "gamma must be a number in [0.0, 1.0]" in failure["error"]
    assert record["steps"] >= 6 * RUN_STEPS and record["best_genome"]["gamma"] <= 1.0
    assert record["genomes"] > len(record["failures"])


def test_a_study_that_raises_is_not_recorded_and_the_queue_goes_on(tmp_path, capsys):
    problem = replace(PROBLEM, budget=RUN_STEPS)
    with pytest.raises(SystemExit, match=r"1 studies of smoke failed \(hyperband seed 0\)"):
        tuners.run_studies(problem, ("hyperband", "random"), range(1), tmp_path)
    assert (tmp_path / "smoke" / "random" / "seed_0.json").exists()
    assert not (tmp_path / "smoke" / "hyperband").exists()
    assert "hyperband seed 0: failed, not recorded: ValueError: arm must be one of" in capsys.readouterr().out


def test_an_unknown_arm_is_refused():
    with pytest.raises(ValueError, match="arm must be one of"):
        tuners.study(PROBLEM, "hyperband", 0)


@pytest.mark.parametrize("name", sorted(tuners.problems()))
def test_every_corner_of_a_problems_search_space_is_a_model_the_algorithm_accepts(name):
    # a genome the constructor refuses would end an Optuna study with an error (a start of the exploration
    # sigma below the recipe's floor did); the env does not take part in the arguments' checks
    import itertools

    from sb3_tocla import registry

    problem = tuners.problems()[name]
    algorithm = registry.ALGORITHMS[problem.algo].algorithm_class
    for corner in itertools.product(*[(low, high) for _, low, high, _ in problem.genes]):
        genome = {gene[0]: value for gene, value in zip(problem.genes, corner, strict=True)}
        algorithm("MlpPolicy", "Pendulum-v1", **problem.fixed_kwargs, **genome)
