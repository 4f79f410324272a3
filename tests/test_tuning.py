"""Tuning with GEGA: the fitness of Equ. 16, SB3Fitness's learning runs, short real studies and the CLI."""

import itertools
import json
import math
from dataclasses import asdict

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

import gega
from sb3_tocla import TOCLA
from sb3_tocla.experiments.learn import learning_run
from sb3_tocla.tuning import SB3Fitness, area_lower_bound, area_to_best, paper_genes
from sb3_tocla.tuning import sb3_fitness as sb3_fitness_module
from sb3_tocla.tuning.cli import main
from sb3_tocla.tuning.episodes import NO_TIME_LIMIT_STEPS, episode_budget

# "module:id": gymnasium imports conftest first, which registers the id, in the worker processes too
ENV_ID = "conftest:TuningMoveToTarget-v0"
TINY_NET = dict(net_arch=[16, 16])


# ---- Equ. 16 -------------------------------------------------------------------------------------


def test_area_to_best_by_hand():
    # mean curve (-1, 2, 50): |100 + 1| + |100 - 2| + |100 - 50|
    assert area_to_best([[-2.0, 0.0, 40.0], [0.0, 4.0, 60.0]]) == pytest.approx(101 + 98 + 50)
    assert area_to_best([[1.0, 3.0]], best=2.0) == pytest.approx(2.0)


def test_area_to_best_against_brute_force():
    rng = np.random.default_rng(0)
    runs = rng.normal(0.0, 80.0, size=(3, 17)).tolist()
    brute = 0.0
    for e in range(17):
        brute += abs(100.0 - sum(run[e] for run in runs) / 3)
    assert area_to_best(runs) == pytest.approx(brute)
    # the authors' per-run sums of |B - R| are never below Equ. 16
    assert np.mean([sum(abs(100.0 - r) for r in run) for run in runs]) >= area_to_best(runs)


def test_area_lower_bound_never_exceeds_area_to_best():
    """Beginnings of runs bound the whole fitness from below, in floating point too (returns <= B)."""
    rng = np.random.default_rng(0)
    for trial in range(3000):
        n, episodes = rng.integers(1, 4), rng.integers(1, 40)
        best = [100.0, 0.0, -7.3, 1e6][trial % 4]
        scale = [1e-9, 1e-3, 1.0, 1e3, 1e7][rng.integers(5)]
        # some episodes exactly at B, others just under it, or far below
        costs = np.where(rng.random((n, episodes)) < 0.3, 0.0, np.abs(rng.normal(0, scale, (n, episodes))))
        runs = (best - costs).tolist()
        full = area_to_best(runs, best)
        lengths = rng.integers(0, episodes + 1, size=n)
        bound = area_lower_bound([run[:k] for run, k in zip(runs, lengths, strict=True)], n, episodes, best)
        assert bound <= area_lower_bound(runs, n, episodes, best) <= full
    # the margin is tiny: the bound of whole runs is the fitness to about 1e-9
    runs = [[-50.0, 20.0, 99.0], [-10.0, 0.0, 100.0]]
    assert area_lower_bound(runs, 2, 3, 100.0) == pytest.approx(area_to_best(runs), rel=1e-8)
    assert area_lower_bound([runs[0][:1]], 2, 3, 100.0) == pytest.approx(150.0 / 2, rel=1e-8)
    with pytest.raises(ValueError, match="not an upper bound"):
        area_lower_bound([[100.5]], 1, 1, 100.0)


@pytest.mark.parametrize(
    "runs, match", [([[1.0, 2.0], [1.0]], "same number of episodes"), ([], "runs is empty"), ([[], []], "no episodes")]
)
def test_area_to_best_refuses(runs, match):
    with pytest.raises(ValueError, match=match):
        area_to_best(runs)


# ---- learning runs -------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", ["TOCLA", TOCLA])
def test_run_trains_exactly_the_episodes(algo):
    fitness = SB3Fitness(algo, ENV_ID, dict(policy_kwargs=TINY_NET), episodes=3, env_kwargs=dict(max_steps=7))
    genome = dict(actor_learning_rate=1e-3, critic_learning_rate=1e-3, td_lambda=0.5)
    result = fitness.run(genome, seed=3)
    returns = result["returns"]
    assert len(returns) == 3 and all(isinstance(r, float) for r in returns) and result["steps"] == 3 * 7
    assert result == fitness.run(genome, seed=3)
    assert returns != fitness.run(genome, seed=4)["returns"]


def test_run_stops_once_its_bound_passes_stop_at():
    """Given stop_at, a run ends after the first episode whose partial sum proves the fitness >= stop_at."""
    fitness = SB3Fitness("TOCLA", ENV_ID, dict(policy_kwargs=TINY_NET), episodes=6, best=0.0, env_kwargs=dict(max_steps=7))
    genome = dict(actor_learning_rate=1e-3, critic_learning_rate=1e-3, td_lambda=0.5)
    full = fitness.run(genome, seed=3)
    returns = full["returns"]
    assert len(returns) == 6 and full["steps"] == 42 and max(returns) <= 0.0
    stop_at = fitness.lower_bound([returns[:2]])
    assert fitness.lower_bound([returns[:1]]) < stop_at
    pruned = fitness.run(genome, seed=3, stop_at=stop_at)
    assert isinstance(pruned, gega.Pruned)
    # the same episodes as the full run, up to the second one: 14 steps learned instead of 42
    assert pruned.result == dict(returns=returns[:2], steps=14)
    # the bound of the pruned evaluation: >= stop_at, <= the true fitness
    other = fitness.run(genome, seed=4)
    assert stop_at <= fitness.combine([pruned, other]) <= fitness.combine([full, other])
    # a stop_at it never reaches: the whole run, as without it
    assert fitness.run(genome, seed=3, stop_at=fitness.lower_bound([returns]) + 1.0) == full


def test_run_with_a_return_above_best_raises_only_when_pruning():
    genome = dict(actor_learning_rate=1e-3, critic_learning_rate=1e-3, td_lambda=0.5)
    kwargs = dict(fixed_kwargs=dict(policy_kwargs=TINY_NET), episodes=3, env_kwargs=dict(max_steps=7))
    returns = SB3Fitness("TOCLA", ENV_ID, **kwargs).run(genome, seed=3)["returns"]
    fitness = SB3Fitness("TOCLA", ENV_ID, best=min(returns) - 0.01, **kwargs)  # B below every return
    assert fitness.run(genome, seed=3)["returns"] == returns
    with pytest.raises(gega.PruningError, match="not an upper bound"):
        fitness.run(genome, seed=3, stop_at=math.inf)
    with pytest.raises(gega.PruningError, match="not an upper bound"):
        fitness.combine([gega.Pruned(dict(returns=returns[:1], steps=7)), dict(returns=returns, steps=21)])


def test_run_restores_torch_threads():
    import torch as th

    th.set_num_threads(2)
    SB3Fitness("AC", ENV_ID, dict(policy_kwargs=TINY_NET), episodes=1).run({}, seed=0)
    assert th.get_num_threads() == 2


def test_episode_budget_is_the_episodes_times_the_time_limit():
    with gym.make(ENV_ID, max_episode_steps=7) as env:
        assert episode_budget(env, 3) == 21
    with gym.make(ENV_ID) as env:  # the env truncates its episodes itself: no time limit for SB3 to know of
        assert episode_budget(env, 3) == NO_TIME_LIMIT_STEPS


class RecordingSchedule:
    """A constant learning rate that records the remaining progress SB3 calls it with."""

    def __init__(self) -> None:
        self.progress: list[float] = []

    def __call__(self, progress_remaining: float) -> float:
        self.progress.append(progress_remaining)
        return 1e-3


def test_a_schedule_sees_the_same_progress_in_tuning_and_in_learn():
    """A genome's runs and the experiments' learning runs are one routine, with one total_timesteps."""
    env_kwargs = dict(max_episode_steps=7)  # a time limit: 3 episodes take at most 21 steps
    in_tuning, in_learn = RecordingSchedule(), RecordingSchedule()
    fitness = SB3Fitness(
        "TOCLA", ENV_ID, dict(policy_kwargs=TINY_NET, actor_learning_rate=in_tuning), episodes=3, env_kwargs=env_kwargs
    )
    genome = dict(critic_learning_rate=1e-3, td_lambda=0.5)
    tuned = fitness.run(genome, seed=3)
    kwargs = dict(policy_kwargs=TINY_NET, actor_learning_rate=in_learn, **genome)
    learned = learning_run("TOCLA", kwargs, 3, 3, ENV_ID, env_kwargs)
    assert learned["returns"] == tuned["returns"] and learned["lengths"] == [7, 7, 7]
    assert in_learn.progress == in_tuning.progress
    # the progress over the 21 steps: from 1 at the first step to 1/21 at the last
    assert in_tuning.progress[0] == 1.0 and min(in_tuning.progress) == pytest.approx(1 / 21)
    assert {round(p * 21, 9) for p in in_tuning.progress} <= set(range(1, 22))


def test_spawned_workers_reproduce_the_fitness():
    # the fitness pickles to spawned worker processes, and a worker's run equals this process's
    fitness = SB3Fitness("TOCLA", "Pendulum-v1", dict(policy_kwargs=TINY_NET), episodes=1, repeats=1)
    ga = gega.GEGA(paper_genes("TOCLA"), population_size=2, generations=0, tournament_size=2, seed=0)
    result = gega.run(ga, fitness.as_fitness(), workers=2, verbose=0)
    first = result.evaluations[0]
    assert first["errors"] == []
    assert first["fitness"] == fitness.combine([fitness.run(first["genome"], first["seeds"][0])])


def test_pruned_study_on_tocla_is_the_unpruned_one():
    # one run per genome: a child's run stops as soon as its own returns put it behind its worse parent
    fitness = SB3Fitness(
        "TOCLA", ENV_ID, dict(policy_kwargs=TINY_NET), episodes=6, repeats=1, best=0.0, env_kwargs=dict(max_steps=7)
    )

    def study(prune):
        ga = gega.GEGA(paper_genes("TOCLA"), population_size=4, generations=6, tournament_size=2, seed=1)
        return gega.run(ga, fitness.as_fitness(), prune=prune, verbose=0)

    full, pruned = study(prune=False), study(prune=True)
    assert pruned.n_pruned >= 2
    assert [e["accepted"] for e in pruned.evaluations] == [e["accepted"] for e in full.evaluations]
    assert pruned.generations == full.generations and pruned.population == full.population
    steps = [sum(r["steps"] for e in result.evaluations for r in e["results"]) for result in (full, pruned)]
    assert steps[1] < steps[0] == 10 * 6 * 7


# ---- short real studies --------------------------------------------------------------------------


def _check_study(result, fitness, population, generations):
    assert len(result.evaluations) == result.n_evaluated == population + generations
    assert all(len(e["seeds"]) == fitness.repeats and e["errors"] == [] for e in result.evaluations)
    assert len({s for e in result.evaluations for s in e["seeds"]}) == fitness.repeats * len(result.evaluations)
    assert all(math.isfinite(e["fitness"]) for e in result.evaluations)
    assert result.stop_reason == "generations"


def test_study_on_tocla():
    fitness = SB3Fitness(TOCLA, ENV_ID, dict(policy_kwargs=TINY_NET), episodes=2, repeats=2)
    ga = gega.GEGA(paper_genes("TOCLA"), population_size=2, generations=1, tournament_size=2, seed=1)
    result = gega.run(ga, fitness.as_fitness(), verbose=0)
    _check_study(result, fitness, 2, 1)
    assert set(result.best_genome) == {"actor_learning_rate", "critic_learning_rate", "td_lambda"}
    # the recorded seeds reproduce the best fitness
    best = next(e for e in result.evaluations if e["genome"] == result.best_genome)
    assert fitness.combine([fitness.run(best["genome"], s) for s in best["seeds"]]) == result.best_fitness


def test_study_on_sb3_ppo():
    # 2 episodes of 40 steps: one PPO update after 64 steps
    fixed = dict(n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[16]))
    fitness = SB3Fitness(PPO, ENV_ID, fixed, episodes=2, repeats=2, env_kwargs=dict(max_steps=40))
    ga = gega.GEGA(paper_genes("PPO"), population_size=2, generations=1, tournament_size=2, seed=1)
    result = gega.run(ga, fitness.as_fitness(), verbose=0)
    _check_study(result, fitness, 2, 1)
    assert set(result.best_genome) == {"learning_rate"}


# ---- the command line ----------------------------------------------------------------------------


def _cli_args(output):
    # a built-in env: the study's runs go to spawned worker processes, which do not see ENV_ID
    return [
        "--algo", "tocla", "--env", "Pendulum-v1", "--output", str(output), "--population", "2", "--tournament", "2",
        "--generations", "2", "--episodes", "2", "--repeats", "1", "--verbose", "0",
        "--fixed-kwargs", json.dumps(dict(policy_kwargs=TINY_NET)),
    ]  # fmt: skip


def test_cli_runs_and_resumes(tmp_path, monkeypatch, capsys):
    output = tmp_path / "study"
    assert main(_cli_args(output)) == 0
    assert "best genome" in capsys.readouterr().out
    checkpoint = (output / "checkpoint.jsonl").read_bytes()
    result = json.loads((output / "result.json").read_text())
    assert len(result["evaluations"]) == 4 and result["stop_reason"] == "generations"
    assert result == json.loads(json.dumps(asdict(gega.load_result(output / "checkpoint.jsonl"))))

    calls = itertools.count()

    def counting_run(self, genome, seed):
        next(calls)
        raise AssertionError("a finished run was re-run")

    monkeypatch.setattr(sb3_fitness_module.SB3Fitness, "run", counting_run)
    assert main([*_cli_args(output), "--resume"]) == 0
    assert next(calls) == 0
    assert (output / "checkpoint.jsonl").read_bytes() == checkpoint
    assert json.loads((output / "result.json").read_text()) == result


def test_cli_refuses_to_mix_studies(tmp_path, capsys):
    output = tmp_path / "study"
    main(_cli_args(output))
    with pytest.raises(SystemExit):
        main(_cli_args(output))
    assert "--resume" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*_cli_args(output), "--resume", "--episodes", "3"])
    assert "episodes" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*_cli_args(output), "--resume", "--seed", "5"])
    assert "other settings" in capsys.readouterr().err


def _no_study(*args, **kwargs):
    raise AssertionError("the study started")


def _case_id(extra):
    # e.g. "threshold=nan"
    return "=".join(extra[0].lstrip("-").split("=") + extra[1:2])


# every option of the command, with values it refuses before any work: (extra arguments, what the message says)
TUNE_REFUSALS = [
    (["--algo", "DQN"], "argument --algo: invalid choice: 'DQN'"),
    (["--env", "NoSuchEnv-v0"], "argument --env: must be a registered gymnasium environment id, got 'NoSuchEnv-v0'"),
    (["--env", ""], "argument --env: must be a registered gymnasium environment id, got ''"),
    (["--output", "{file}"], "argument --output: must be a folder (existing or new)"),
    (["--workers", "0"], "argument --workers: must be an integer >= 1, got '0'"),
    (["--workers", "two"], "argument --workers: must be an integer >= 1, got 'two'"),
    (["--resume"], "argument --resume: {output} holds no study to resume"),
    (["--seed", "-1"], "argument --seed: must be an integer >= 0, got '-1'"),
    (["--population", "1"], "argument --population: must be >= 2 and >= --tournament (2), got 1"),
    (["--population", "3", "--tournament", "4"], "argument --population: must be >= 2 and >= --tournament (4), got 3"),
    (["--generations", "0"], "argument --generations: must be an integer >= 1, got '0'"),
    (["--tournament", "0"], "argument --tournament: must be an integer >= 1, got '0'"),
    (["--threshold", "nan"], "argument --threshold: must be a finite number, got 'nan'"),
    (["--threshold=-inf"], "argument --threshold: must be a finite number, got '-inf'"),
    (["--termination-generations", "-1"], "argument --termination-generations: must be an integer >= 0, got '-1'"),
    (["--batch", "0"], "argument --batch: must be an integer >= 1, got '0'"),
    (["--episodes", "0"], "argument --episodes: must be an integer >= 1, got '0'"),
    (["--repeats", "-2"], "argument --repeats: must be an integer >= 1, got '-2'"),
    (["--best", "inf"], "argument --best: must be a finite number, got 'inf'"),
    (["--fixed-kwargs", "{"], "argument --fixed-kwargs: must be a JSON object, got '{', which is not valid JSON"),
    (["--fixed-kwargs", "[1]"], "argument --fixed-kwargs: must be a JSON object ({...}), got '[1]'"),
    (["--fixed-kwargs", '{"seed": 1}'], "argument --fixed-kwargs: must not set ['seed']"),
    (["--fixed-kwargs", '{"gamma": 7}'], "--fixed-kwargs make no model that runs: ValueError: gamma must be a number in"),
    (["--env-kwargs", "3"], "argument --env-kwargs: must be a JSON object ({...}), got '3'"),
    (["--env-kwargs", '{"g": 9.8, "no_such": 1}'], "--fixed-kwargs make no model that runs: TypeError:"),
    (["--verbose", "2"], "argument --verbose: invalid choice: 2"),
]  # --no-prune is a flag: it takes no value


@pytest.mark.parametrize("extra, message", TUNE_REFUSALS, ids=[_case_id(e) for e, _ in TUNE_REFUSALS])
def test_cli_refuses_a_bad_value_of_every_option_before_any_work(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.setattr(gega, "run", _no_study)
    output, file = tmp_path / "study", tmp_path / "a_file"
    file.write_text("")
    extra = [str(file) if e == "{file}" else e for e in extra]
    with pytest.raises(SystemExit) as exit_info:
        main([*_cli_args(output), *extra])
    assert exit_info.value.code == 2
    assert message.replace("{output}", str(output)) in capsys.readouterr().err
    assert not output.exists()  # nothing written


def test_cli_stops_with_the_model_error_before_the_study(tmp_path, capsys):
    # a model that cannot be made fails the command before any run, with the model's own error
    output = tmp_path / "study"
    with pytest.raises(SystemExit) as exit_info:
        main([*_cli_args(output), "--fixed-kwargs", '{"gamma": 7}'])
    assert exit_info.value.code == 2
    assert "ValueError: gamma must be a number in [0.0, 1.0], got 7" in capsys.readouterr().err
    assert not (output / "checkpoint.jsonl").exists()


def _fails(genome):
    raise ValueError("this genome's run fails")


def test_cli_exits_1_when_every_evaluation_failed(tmp_path, capsys, monkeypatch):
    # a fitness whose every run fails, in place of the model's: the study runs, and finds nothing
    run = gega.run
    monkeypatch.setattr(gega, "run", lambda ga, fitness, **kwargs: run(ga, _fails, **kwargs))
    assert main(_cli_args(tmp_path / "study")) == 1
    captured = capsys.readouterr()
    assert "4 of 4 evaluations failed; the first: ValueError: this genome's run fails" in captured.err
    assert "every evaluation failed" in captured.err
    assert "best genome" not in captured.out


# ---- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(algo="DQN"), "algo must be"),
        (dict(algo=dict), "algo must be"),
        (dict(episodes=0), "episodes"),
        (dict(episodes=2.5), "episodes"),
        (dict(repeats=0), "repeats"),
        (dict(best=math.inf), "best"),
        (dict(fixed_kwargs=dict(seed=1)), "seed"),
    ],
)
def test_bad_fitness_arguments(kwargs, match):
    kwargs = {"algo": "TOCLA", "env_id": ENV_ID, **kwargs}
    with pytest.raises(ValueError, match=match):
        SB3Fitness(**kwargs)


def test_genome_clashing_with_fixed_kwargs():
    fitness = SB3Fitness("TOCLA", ENV_ID, dict(td_lambda=0.5), episodes=1)
    with pytest.raises(ValueError, match="td_lambda"):
        fitness.run(dict(td_lambda=0.9), seed=0)


def test_paper_genes():
    assert [g.name for g in paper_genes("AC")] == ["actor_learning_rate", "critic_learning_rate"]
    genes = paper_genes("FAC")
    assert [(g.name, g.low, g.high, g.mutation, g.tolerance) for g in genes] == [
        ("actor_learning_rate", 1e-6, 1e-1, "log", 1e-6),
        ("critic_learning_rate", 1e-6, 1e-1, "log", 1e-6),
        ("td_lambda", 0.0, 1.0, "linear", 1e-6),
    ]
    assert [g.name for g in paper_genes("SAC")] == ["learning_rate"]
    with pytest.raises(ValueError, match="TOCLA"):
        paper_genes("DQN")
