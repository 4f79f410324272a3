"""The RL Baselines3 Zoo integration: registration, the shipped hyper-parameters, train / enjoy /
plots / Optuna through ``python -m sb3_tocla.zoo``, and the comparison with SB3's algorithms."""

from __future__ import annotations

import inspect
import json
import math
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
import optuna
import pytest
import yaml

from sb3_tocla import TOCLA
from sb3_tocla.experiments.paper import TABLE_III
from sb3_tocla.tuning.search_spaces import LEARNING_RATE_RANGE
from sb3_tocla.version import __version__
from sb3_tocla.zoo import ALGORITHMS, _train_args, comparison, hyperparams_file, layout, main, register, runner, sample_params
from sb3_tocla.zoo import suite as suite_tasks
from sb3_tocla.zoo.curves import RunCurve, merge_episodes, return_at, solve_step, training_curve
from sb3_tocla.zoo.suite import LONG_RUNS, REFERENCE_TERMS, SUITE, eval_freq, run_steps

ENV = "MountainCarContinuous-v0"
# keys of a Zoo hyper-parameter entry that the Zoo itself reads, not the algorithm's constructor
ZOO_KEYS = {"n_timesteps", "policy", "n_envs", "normalize", "env_wrapper", "frame_stack", "callback", "vec_env_wrapper"}


def test_register_adds_our_algorithms_and_samplers():
    import rl_zoo3
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    register()
    register()  # twice changes nothing
    for name, algo_class in ALGORITHMS.items():
        assert rl_zoo3.ALGOS[name] is algo_class
        assert callable(HYPERPARAMS_SAMPLER[name])
        assert HYPERPARAMS_CONVERTER[name]({"a": 1}) == {"a": 1}
    assert "sac" in rl_zoo3.ALGOS  # the Zoo's own stay


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_hyperparameter_files_name_constructor_arguments(algo):
    entries = yaml.safe_load(hyperparams_file(algo).read_text())
    paper_four = algo != "stream_ac"
    assert set(SUITE) | ({ENV} if paper_four else set(REFERENCE_TERMS)) == set(entries)
    parameters = inspect.signature(ALGORITHMS[algo].__init__).parameters
    for env_id, entry in entries.items():
        unknown = set(entry) - ZOO_KEYS - set(parameters)
        assert not unknown, f"{algo}.yml, {env_id}: not constructor arguments of {ALGORITHMS[algo].__name__}: {unknown}"
        assert entry["n_timesteps"] > 0
    # the suite: one setting for every task, the streaming recipe with the time feature, the suite's steps
    for env_id in SUITE:
        entry = dict(entries[env_id])
        assert entry.pop("n_timesteps") == run_steps(env_id)
        recipe = {"recipe": "streaming"} if paper_four else {}
        assert entry == {"policy": "MlpPolicy", **recipe, "env_wrapper": ["sb3_contrib.common.wrappers.TimeFeatureWrapper"]}
    if paper_four:
        # MountainCarContinuous-v0: the paper's Table III values, which are also the class defaults
        for name, (mean, _) in TABLE_III[algo.upper()].items():
            assert entries[ENV][name] == pytest.approx(mean, rel=1e-9)
            assert ALGORITHMS[algo]._paper_defaults[name] == pytest.approx(mean, rel=1e-9)
        # the paper's settings on the suite, for the "before" rows: the class defaults, the suite's steps
        paper = yaml.safe_load((hyperparams_file(algo).parent / "paper" / f"{algo}.yml").read_text())
        assert paper == {env_id: {"n_timesteps": run_steps(env_id), "policy": "MlpPolicy"} for env_id in SUITE}
    else:
        # stream AC(lambda)'s own terms: the v4 tasks, the steps of its script, the suite's setting
        for env_id, steps in REFERENCE_TERMS.items():
            entry = dict(entries[env_id])
            assert entry.pop("n_timesteps") == steps
            assert entry == {"policy": "MlpPolicy", "env_wrapper": ["sb3_contrib.common.wrappers.TimeFeatureWrapper"]}


def test_the_suite_of_tasks():
    assert len(SUITE) == 9 and set(LONG_RUNS) == {"Hopper-v5", "Walker2d-v5"}
    assert run_steps("Hopper-v5") == 3_000_000 and run_steps("Pendulum-v1") == 100_000
    # an evaluation every 5% of the budget, also in the long runs (so the budget's own is there)
    assert eval_freq("Hopper-v5") == 50_000 and eval_freq("LunarLanderContinuous-v3") == 25_000
    for function in (run_steps, eval_freq):
        with pytest.raises(ValueError, match="env must be a task of the suite"):
            function("MountainCarContinuous-v0")


def test_hyperparameters_file_rejects_unknown_algo():
    with pytest.raises(ValueError, match="algo must be one of"):
        hyperparams_file("sac")


def test_train_reads_our_file_unless_told_otherwise():
    args = ["--algo", "tocla", "--env", ENV]
    assert _train_args(args) == [*args, "--conf-file", str(hyperparams_file("tocla"))]
    assert _train_args(["--algo=cacla"])[-1] == str(hyperparams_file("cacla"))
    own = ["--algo", "tocla", "-conf", "mine.yml"]
    assert _train_args(own) == own
    assert _train_args(["--algo", "sac", "--env", ENV]) == ["--algo", "sac", "--env", ENV]


def test_sampler_draws_the_paper_search_space():
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    low, high = LEARNING_RATE_RANGE
    for _ in range(20):
        trial = study.ask()
        params = sample_params("tocla", trial, 1, 1, {})
        assert set(params) == {"actor_learning_rate", "critic_learning_rate", "td_lambda"}
        assert low <= params["actor_learning_rate"] <= high and low <= params["critic_learning_rate"] <= high
        assert 0.0 <= params["td_lambda"] <= 1.0
        study.tell(trial, 0.0)
    assert set(sample_params("cacla", study.ask(), 1, 1, {})) == {"actor_learning_rate", "critic_learning_rate"}
    # StreamAC: ObGD's step sizes (log-uniform in [0.01, 1]) and lambda
    for _ in range(20):
        params = sample_params("stream_ac", study.ask(), 1, 1, {})
        assert set(params) == {"actor_learning_rate", "critic_learning_rate", "td_lambda"}
        assert 0.01 <= params["actor_learning_rate"] <= 1.0 and 0.01 <= params["critic_learning_rate"] <= 1.0
        assert 0.0 <= params["td_lambda"] <= 1.0


def test_unknown_script_is_named(capsys):
    with pytest.raises(SystemExit, match="unknown script 'trian': choose one of train, enjoy"):
        main(["trian", "--algo", "tocla"])
    main(["--help"])
    assert "python -m sb3_tocla.zoo" in capsys.readouterr().out


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    # two Zoo training runs of TOCLA with one seed, and one with another
    folders = []
    for seed in (3, 3, 4):
        folder = tmp_path_factory.mktemp("zoo")
        main(
            [
                "train",
                "--algo",
                "tocla",
                "--env",
                ENV,
                "-n",
                "1200",
                "-f",
                str(folder),
                "--seed",
                str(seed),
                "--eval-freq",
                "600",
                "--eval-episodes",
                "2",
            ]
        )
        folders.append(folder)
    return folders


def test_train_saves_as_the_zoo_does(trained):
    run = trained[0] / "tocla" / f"{ENV}_1"
    model = TOCLA.load(run / f"{ENV}.zip")
    assert model.num_timesteps == 1200
    # the shipped file's values reached the model
    entry = yaml.safe_load(hyperparams_file("tocla").read_text())[ENV]
    assert model.critic_learning_rate == pytest.approx(entry["critic_learning_rate"])
    assert model.td_lambda == pytest.approx(entry["td_lambda"])
    saved = dict(yaml.load((run / ENV / "config.yml").read_text(), Loader=yaml.UnsafeLoader))
    assert saved["critic_learning_rate"] == pytest.approx(entry["critic_learning_rate"])
    assert (run / "0.monitor.csv").exists() and (run / "evaluations.npz").exists()
    action, _ = model.predict(np.zeros(2, dtype=np.float32), deterministic=True)
    assert action.shape == (1,)


def test_zoo_seed_makes_runs_repeatable(trained):
    params = [TOCLA.load(folder / "tocla" / f"{ENV}_1" / f"{ENV}.zip").policy.state_dict() for folder in trained]
    for name in params[0]:
        assert np.array_equal(params[0][name].numpy(), params[1][name].numpy()), name
    assert any(not np.array_equal(params[0][name].numpy(), params[2][name].numpy()) for name in params[0])


def test_enjoy_and_plots_run_on_our_logs(trained, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    main(["enjoy", "--algo", "tocla", "--env", ENV, "-f", str(trained[0]), "--no-render", "-n", "200", "--seed", "0"])
    assert f"Loading {trained[0]}" in capsys.readouterr().out
    output = tmp_path / "post"
    main(["all_plots", "--algos", "tocla", "--env", ENV, "-f", str(trained[0]), "--no-display", "-o", str(output)])
    assert (tmp_path / "post.pkl").exists()
    main(["plot_train", "--algo", "tocla", "--env", ENV, "-f", str(trained[0]), "-w", "1"])


def test_zoo_optuna_tunes_our_algorithm(tmp_path, capsys):
    optimise = ["-optimize", "--n-trials", "2", "--n-evaluations", "1", "--sampler", "random", "--pruner", "none"]
    run = ["-n", "600", "--eval-episodes", "1", "-f", str(tmp_path), "--seed", "0", "--no-optim-plots"]
    main(["train", "--algo", "fac", "--env", ENV, *optimise, *run])
    out = capsys.readouterr().out
    assert "Number of finished trials:  2" in out
    assert "td_lambda" in out.split("Best trial:")[1]
    assert list((tmp_path / "fac").glob("report_*.csv"))


# ----------------------------------------------------------------------------- learning curves


def test_run_curve_steps_and_validation():
    run = RunCurve([1.0, 2.0, 3.0], [10, 20, 30])
    assert run.steps.tolist() == [10, 30, 60] and len(run) == 3
    with pytest.raises(ValueError, match="of one length"):
        RunCurve([1.0], [1, 2])
    with pytest.raises(ValueError, match="> 0"):
        RunCurve([1.0], [0])


def test_merge_episodes_orders_by_end_time():
    run = merge_episodes([([1.0, 3.0], [5, 5], [1.0, 3.0]), ([2.0], [7], [2.0]), ([], [], [])])
    assert run.returns.tolist() == [1.0, 2.0, 3.0]
    assert run.steps.tolist() == [5, 12, 17]
    with pytest.raises(ValueError, match="empty"):
        merge_episodes([])


def test_return_at_averages_the_episodes_within_the_budget():
    run = RunCurve(np.arange(12.0), [10] * 12)  # episode k ends at 10 (k + 1)
    assert np.isnan(return_at(run, 9))
    assert return_at(run, 10) == 0.0
    assert return_at(run, 35) == pytest.approx(np.mean([0.0, 1.0, 2.0]))
    assert return_at(run, 120) == pytest.approx(np.mean(np.arange(2.0, 12.0)))
    assert return_at(run, 10_000, window=2) == pytest.approx(10.5)
    with pytest.raises(ValueError, match="budget"):
        return_at(run, 0)
    assert training_curve(run, [9, 10, 120])[1:].tolist() == [0.0, pytest.approx(6.5)]


def test_solve_step_needs_a_full_window_at_the_threshold():
    returns = [0.0] * 5 + [95.0] * 12
    run = RunCurve(returns, [100] * len(returns))
    # nine 95s and a 0 average 85.5: the mean of the last 10 reaches 90 only when all ten are 95s,
    # after the 15th episode, at 1,500 steps
    assert solve_step(run, 90.0) == 1500
    assert solve_step(run, 96.0) is None
    assert solve_step(RunCurve([100.0] * 9, [1] * 9), 90.0) is None  # fewer than 10 episodes
    assert solve_step(RunCurve([100.0] * 9, [1] * 9), 90.0, window=1) == 1


# ----------------------------------------------------------------------------- the comparison


@pytest.mark.slow
def test_comparison_runs_reports_and_resumes(tmp_path, capsys):
    output = tmp_path / "cmp"
    args = ["--output", str(output), "--algos", "tocla", "a2c", "--seeds", "1", "--steps", "1500", "--eval-freq", "500",
            "--eval-episodes", "1", "--workers", "2", "--budgets", "1000", "1500"]  # fmt: skip
    comparison.main(args)
    table = (output / "comparison.md").read_text().splitlines()
    assert table[0].startswith("| algorithm | seeds | training return at 1,000 | evaluation return at 1,000 |")
    assert [row.split(" | ")[0] for row in table[2:]] == ["| TOCLA", "| A2C"]
    summary = json.loads((output / "summary.json").read_text())
    tocla = summary["algorithms"]["tocla"]
    assert tocla["seeds"] == 1 and len(tocla["wall_time_s"]) == 1
    # the table's cells are the curves' numbers: TOCLA's training return at 1,500 steps
    run = comparison.load_run(output, 0, "tocla", "MountainCarContinuous-v0")
    assert tocla["training_return"]["1500"][0] == pytest.approx(return_at(run["curve"], 1500))
    assert run["eval_steps"].tolist() == [500, 1000, 1500]
    assert (output / "comparison.png").stat().st_size > 0
    # a second run skips both and reports again
    capsys.readouterr()
    comparison.main(args)
    assert "2 runs already finished" in capsys.readouterr().out
    # other settings in the same folder are refused, by name
    with pytest.raises(SystemExit, match="steps=1500"):
        comparison.main([*args[:7], "--steps", "2000", "--eval-freq", "500"])


@pytest.mark.slow
def test_the_suite_runs_each_task_in_its_folder_and_reports(tmp_path, capsys, monkeypatch):
    # the suite's settings, at a smoke budget: two tasks, our StreamAC and TOCLA with the paper's settings
    def tiny(env, budget_only=False):
        return {"env": env, "steps": 600, "eval_freq": 300, "eval_episodes": 1}

    monkeypatch.setattr(comparison, "_suite_settings", tiny)
    output = tmp_path / "suite"
    args = ["--suite", "--envs", "Pendulum-v1", "MountainCarContinuous-v0", "--algos", "stream_ac", "tocla_paper",
            "--seeds", "1", "--workers", "2", "--output", str(output)]  # fmt: skip
    with pytest.raises(SystemExit) as exit_info:
        comparison.main(args)
    assert (
        exit_info.value.code == 2 and "argument --envs: invalid choice: 'MountainCarContinuous-v0'" in capsys.readouterr().err
    )
    args.remove("MountainCarContinuous-v0")
    comparison.main(args)
    folder = output / "Pendulum-v1"
    assert json.loads((folder / "comparison.json").read_text()) == tiny("Pendulum-v1")
    table = (folder / "comparison.md").read_text().splitlines()
    assert [row.split(" | ")[0] for row in table[2:]] == ["| StreamAC", "| TOCLA (paper)"]
    record = json.loads((folder / "runs" / "seed_0" / "paper" / "tocla" / "run.json").read_text())
    assert record["steps_per_s"] == pytest.approx(600 / record["wall_time_s"]) and record["sb3_tocla"] == __version__
    # what the run ran on: the versions of the packages a result depends on, and the machine
    import gymnasium
    import torch

    assert record["versions"]["gymnasium"] == gymnasium.__version__ and record["versions"]["torch"] == torch.__version__
    assert set(record["versions"]) >= {"stable_baselines3", "mujoco", "box2d", "numpy"}
    assert record["machine"]["cpu"] and record["machine"]["cpu_count"] == os.cpu_count()
    # the paper's file: the class defaults (no recipe), as the Zoo recorded the run's settings
    config = (folder / "runs" / "seed_0" / "paper" / "tocla" / "Pendulum-v1_1" / "Pendulum-v1" / "config.yml").read_text()
    assert "recipe" not in config and "TimeFeatureWrapper" not in config
    config = (folder / "runs" / "seed_0" / "stream_ac" / "Pendulum-v1_1" / "Pendulum-v1" / "config.yml").read_text()
    assert "TimeFeatureWrapper" in config
    capsys.readouterr()
    comparison.main(args)
    assert "2 runs already finished" in capsys.readouterr().out


@pytest.mark.slow
def test_sb3s_wall_clock_runs_get_the_wall_time_of_ours(tmp_path, capsys, monkeypatch):
    # a smoke suite of one task, our TOCLA on it, then SAC for the wall time TOCLA took to the budget
    monkeypatch.setattr(
        comparison,
        "_suite_settings",
        lambda env, budget_only=False: {"env": env, "steps": 600, "eval_freq": 300, "eval_episodes": 1},
    )
    # (the wall-clock runs' budget of steps: more than SAC makes in the seconds of ours)
    monkeypatch.setattr(suite_tasks, "SUITE", {"Pendulum-v1": 100_000})
    monkeypatch.setattr(suite_tasks, "WALL_CLOCK_TASKS", ("Pendulum-v1",))
    monkeypatch.setattr(suite_tasks, "WALL_CLOCK_EVAL_FREQ", {"sac": 200, "ppo": 200})
    output = tmp_path / "suite"
    base = ["--suite", "--seeds", "1", "--output", str(output)]
    # SAC acts at random for its first 1,000 steps: its first episode and evaluation (at 200) come within the
    # seconds of ours however loaded the machine (its updates, from step 100 by default, take ~10 ms each)
    wall_clock = [*base, "--wall-clock", "--algos", "sac", "--hyperparams", "learning_starts:1000"]
    with pytest.raises(SystemExit, match="no finished run of ours on Pendulum-v1"):
        comparison.main(wall_clock)
    comparison.main([*base, "--algos", "tocla"])
    ours = output / "Pendulum-v1" / "runs" / "seed_0" / "tocla" / "Pendulum-v1_1"
    rows = (ours / "0.monitor.csv").read_text().splitlines()[2:]
    assert len(rows) == 3  # 3 episodes of 200 steps: the wall time at the budget (past its end) is the third's
    seconds = math.ceil(float(rows[-1].split(",")[2]))
    comparison.main(wall_clock)
    folder = output / "Pendulum-v1" / "wall-clock" / "sac"
    settings = json.loads((folder / "comparison.json").read_text())
    assert settings == {"env": "Pendulum-v1", "steps": 100_000, "eval_freq": 200, "eval_episodes": 1,
                        "hyperparams": ["learning_starts:1000"], "seconds": seconds}  # fmt: skip
    record = json.loads((folder / "runs" / "seed_0" / "sac" / "run.json").read_text())
    stop = "sb3_tocla.zoo.callbacks.StopTrainingAfter"
    assert any(stop in part and f"'seconds': {seconds}" in part for part in record["command"])
    # its steps: those of its finished episodes (the clock may have stopped it before the budget)
    lengths = [int(row.split(",")[1]) for row in (folder / "runs" / "seed_0" / "sac" / "Pendulum-v1_1" / "0.monitor.csv")
               .read_text().splitlines()[2:]]  # fmt: skip
    assert record["steps_run"] == sum(lengths) < 100_000
    assert f"StopTrainingAfter: {seconds:g} s reached" in (folder / "runs" / "seed_0" / "sac.log").read_text()
    assert record["steps_per_s"] == pytest.approx(record["steps_run"] / record["wall_time_s"])
    report = (output / "benchmark.md").read_text()
    assert f"ran {seconds:,} s a run" in report and "| SAC | 1 |" in report and "| TOCLA | 1 |" in report
    # resumed with its recorded seconds; a wrong algorithm or task is refused by name
    capsys.readouterr()
    comparison.main(wall_clock)
    assert f"Pendulum-v1: {seconds:g} s a run (recorded)" in capsys.readouterr().out
    # other settings on resume are refused; another algorithm of the task gets the same seconds
    with pytest.raises(SystemExit, match=r"hyperparams=\['learning_starts:1000'\] \(asked \['gamma:0.9'\]\)"):
        comparison.main([*wall_clock, "--hyperparams", "gamma:0.9"])
    jobs = []
    monkeypatch.setattr(comparison, "run_jobs", lambda queued, **kwargs: jobs.extend(queued) or 0)
    comparison.main([*base, "--wall-clock", "--algos", "ppo"])
    assert [(job.algo, job.settings["seconds"], job.settings["eval_freq"]) for job in jobs] == [("ppo", seconds, 200)]
    for extra, message in [
        (
            ["--algos", "tocla"],
            "argument --algos: with --wall-clock, SB3's algorithms of the wall-clock runs (sac, ppo), got tocla",
        ),
        (
            ["--envs", "Pendulum-v1", "--hyperparams", "callback:None"],
            "argument --hyperparams: not callback with --wall-clock",
        ),
    ]:
        with pytest.raises(SystemExit) as exit_info:
            comparison.main([*base, "--wall-clock", *extra])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("option", ["--wall-clock", "--no-long-runs"])
def test_suite_options_need_the_suite(tmp_path, capsys, option):
    with pytest.raises(SystemExit) as exit_info:
        comparison.main(["--output", str(tmp_path), option])
    assert exit_info.value.code == 2 and f"argument {option}: only with --suite" in capsys.readouterr().err


def test_no_long_runs_ends_every_run_at_its_budget(tmp_path, monkeypatch):
    jobs = []
    monkeypatch.setattr(comparison, "run_jobs", lambda queued, **kwargs: jobs.extend(queued) or 0)
    output = tmp_path / "suite"
    comparison.main(["--suite", "--envs", "Hopper-v5", "Pendulum-v1", "--algos", "tocla", "--seeds", "1", "--output",
                     str(output), "--no-long-runs"])  # fmt: skip
    assert {job.settings["env"]: job.settings["steps"] for job in jobs} == {"Hopper-v5": 1_000_000, "Pendulum-v1": 100_000}
    jobs.clear()
    comparison.main(["--suite", "--envs", "Hopper-v5", "--algos", "tocla", "--seeds", "1", "--output", str(tmp_path / "long")])
    assert [job.settings["steps"] for job in jobs] == [3_000_000]


@pytest.mark.slow
def test_the_suite_runs_on_a_dask_cluster(tmp_path):
    import distributed

    output = tmp_path / "suite"
    settings = {"env": "Pendulum-v1", "steps": 400, "eval_freq": 200, "eval_episodes": 1}
    jobs = [comparison.Job(output / "Pendulum-v1", settings, algo, 0) for algo in ("stream_ac", "tocla")]
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster, distributed.Client(cluster) as client:
        assert comparison.run_jobs(jobs, executor=client.get_executor(), verbose=0) == 0
    for algo in ("stream_ac", "tocla"):
        record = json.loads((output / "Pendulum-v1" / "runs" / "seed_0" / algo / "run.json").read_text())
        assert record["steps"] == 400 and record["env"] == "Pendulum-v1"
        run = comparison.load_run(output / "Pendulum-v1", 0, algo, "Pendulum-v1")
        assert run["eval_steps"].tolist() == [200, 400] and run["curve"].steps[-1] == 400


def _sleeping_runs(monkeypatch, seconds: float) -> None:
    # every run's "Zoo process" makes its run folder, sleeps and ends with status 0 (then run.json is written)
    def command(settings, algo, seed, output):
        folder = layout.run_folder(output, seed, algo)
        return [sys.executable, "-c", f"import os, time; os.makedirs({str(folder)!r}); time.sleep({seconds})"]

    monkeypatch.setattr(runner, "_command", command)


def test_a_drain_lets_the_runs_in_progress_finish_and_starts_no_more(tmp_path, monkeypatch):
    _sleeping_runs(monkeypatch, 2.0)
    settings = {"env": "Pendulum-v1", "steps": 100, "eval_freq": 50, "eval_episodes": 1}
    jobs = [comparison.Job(tmp_path / "cmp", settings, "tocla", seed) for seed in range(4)]
    runs = tmp_path / "cmp" / "runs"
    drain = threading.Event()

    def drain_once_two_run():  # the two first runs' processes have made their folders; they sleep on for 2 s
        deadline = time.monotonic() + 60
        while len(list(runs.glob("seed_*/tocla"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        drain.set()

    threading.Thread(target=drain_once_two_run, daemon=True).start()
    assert comparison.run_jobs(jobs, workers=2, verbose=0, drain=drain) == 0
    assert sorted(p.parent.parent.name for p in runs.glob("seed_*/tocla/run.json")) == ["seed_0", "seed_1"]
    assert sorted(p.name for p in runs.iterdir()) == ["seed_0", "seed_1"]  # nothing of the runs not started

    # the same jobs again, without a drain, run the two that did not start
    assert comparison.run_jobs(jobs, workers=2, verbose=0) == 0
    assert len(list(runs.glob("seed_*/tocla/run.json"))) == 4


def test_a_task_whose_simulator_is_missing_ends_the_command_before_any_run(tmp_path, monkeypatch):
    import gymnasium as gym

    _sleeping_runs(monkeypatch, 0.0)
    make = gym.make

    def make_without_box2d(env_id, **kwargs):
        if env_id == "LunarLanderContinuous-v3":
            raise gym.error.DependencyNotInstalled('Box2D is not installed, run `pip install "gymnasium[box2d]"`')
        return make(env_id, **kwargs)

    monkeypatch.setattr(gym, "make", make_without_box2d)
    settings = {"env": "Pendulum-v1", "steps": 100, "eval_freq": 50, "eval_episodes": 1}
    jobs = [comparison.Job(tmp_path / "pendulum", settings, "tocla", 0)]
    lunar = {**settings, "env": "LunarLanderContinuous-v3"}
    jobs.append(comparison.Job(tmp_path / "lunar", lunar, "tocla", 0))
    with pytest.raises(SystemExit, match=r"LunarLanderContinuous-v3 cannot be made on this machine \(Box2D is not"):
        comparison.run_jobs(jobs, workers=2, verbose=0)
    assert not list(tmp_path.glob("*/runs"))  # no run started, not even the Pendulum one
    # once its runs are finished the task is not made again
    comparison.run_jobs(jobs[:1], verbose=0)
    (tmp_path / "lunar" / "runs" / "seed_0" / "tocla").mkdir(parents=True)
    (tmp_path / "lunar" / "runs" / "seed_0" / "tocla" / "run.json").write_text("{}")
    assert comparison.run_jobs(jobs, workers=2, verbose=0) == 0


def test_a_drain_set_before_the_start_runs_nothing_and_fails_nothing(tmp_path, monkeypatch):
    _sleeping_runs(monkeypatch, 0.0)
    settings = {"env": "Pendulum-v1", "steps": 100, "eval_freq": 50, "eval_episodes": 1}
    drain = threading.Event()
    drain.set()
    jobs = [comparison.Job(tmp_path / "cmp", settings, algo, 0) for algo in ("tocla", "ac", "cacla")]
    assert comparison.run_jobs(jobs, workers=2, verbose=0, drain=drain) == 0
    assert not (tmp_path / "cmp" / "runs").exists()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--suite", "--steps", "100"], "argument --suite: not with --steps: the suite sets them for each task"),
        (["--suite", "--env", "Pendulum-v1", "--budgets", "10"], "not with --env, --budgets"),
        (["--envs", "Pendulum-v1"], "argument --envs: only with --suite"),
        (["--suite", "--algos", "tocla", "ppo"], "argument --algos: no hyper-parameters for Ant-v5 of tocla, Ant-v5 of ppo"),
    ],
)
def test_the_suite_refuses_what_it_sets_itself(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.setattr(comparison, "_has_hyperparams", lambda algo, env: env != "Ant-v5")
    monkeypatch.setattr(comparison, "run_jobs", _no_work)
    monkeypatch.setattr(comparison, "report", _no_work)
    with pytest.raises(SystemExit) as exit_info:
        comparison.main(["--output", str(tmp_path / "suite"), *extra])
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "suite").exists()


def test_comparison_records_a_failing_run(tmp_path):
    # our hyper-parameter files have no entry for CartPole-v1: the Zoo stops with an error
    output = tmp_path / "cmp"
    settings = {"env": "CartPole-v1", "steps": 100, "eval_freq": 50, "eval_episodes": 1}
    assert comparison.run_all(output, ["tocla"], [0], settings, verbose=0) == 1
    error = (output / "runs" / "seed_0" / "tocla.error.txt").read_text()
    assert "Hyperparameters not found" in error
    assert not (output / "runs" / "seed_0" / "tocla" / "run.json").exists()
    with pytest.raises(SystemExit, match="no finished run"):
        comparison.report(output, solved_return=0.0)


def test_comparison_report_only_needs_a_comparison(tmp_path):
    with pytest.raises(SystemExit, match="no comparison in"):
        comparison.main(["--output", str(tmp_path), "--report-only"])
    with pytest.raises(SystemExit):
        comparison.main(["--output", str(tmp_path), "--seeds", "0"])


def test_committed_comparison_regenerates_its_table(tmp_path):
    # the report is a function of the committed data alone: monitor files, evaluations, run.json
    import shutil
    from pathlib import Path

    committed = Path(__file__).parent.parent / "results" / "comparison"
    shutil.copy(committed / "comparison.json", tmp_path / "comparison.json")
    kept = 0
    for path in (committed / "runs").rglob("*"):
        if path.name == "run.json" or path.name == "evaluations.npz" or path.name.endswith(".monitor.csv"):
            target = tmp_path / path.relative_to(committed)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(path, target)
            kept += 1
    assert kept >= 3 * len(list((committed / "runs").rglob("run.json"))) > 0
    comparison.report(tmp_path)
    assert (tmp_path / "comparison.md").read_text() == (committed / "comparison.md").read_text()


def test_docs_show_the_committed_comparison_table():
    from pathlib import Path

    root = Path(__file__).parent.parent
    table = (root / "results" / "comparison" / "comparison.md").read_text().splitlines()
    page = (root / "docs" / "comparison.md").read_text().splitlines()
    assert table and all(line in page for line in table), "docs/comparison.md does not show results/comparison/comparison.md"


def _no_work(*args, **kwargs):
    raise AssertionError("the work started")


# every option, with values it refuses before any work: (extra arguments, what the message says)
COMPARISON_REFUSALS = [
    (["--output", "{file}"], "argument --output: must be a folder (existing or new)"),
    (["--algos", "dqn"], "argument --algos: invalid choice: 'dqn'"),
    (["--algos", "tocla", "a2c", "tocla"], "argument --algos: each algorithm once, got tocla more than once"),
    (["--seeds", "0"], "argument --seeds: must be an integer >= 1, got '0'"),
    (["--env", "NoSuchEnv-v0"], "argument --env: must be a registered gymnasium environment id, got 'NoSuchEnv-v0'"),
    (["--env", "CartPole-v1"], "argument --env: no hyper-parameters for CartPole-v1 of tocla"),
    # the Zoo's own files have a default entry, which its train takes for an env of their own
    (["--algos", "ppo", "tocla", "--env", "CartPole-v1"], "argument --env: no hyper-parameters for CartPole-v1 of tocla (in"),
    (["--steps", "-5"], "argument --steps: must be an integer >= 1, got '-5'"),
    (["--eval-freq", "0"], "argument --eval-freq: must be an integer >= 1, got '0'"),
    (["--eval-freq", "3000"], "argument --eval-freq: must be <= --steps (2000), got 3000"),
    (["--eval-episodes", "0"], "argument --eval-episodes: must be an integer >= 1, got '0'"),
    (["--workers", "0"], "argument --workers: must be an integer >= 1, got '0'"),
    (["--hyperparams", "td_lambda=0.5"], "argument --hyperparams: must be NAME:VALUE (as the Zoo's --hyperparams), got"),
    (["--budgets", "1000", "0"], "argument --budgets: must be an integer >= 1, got '0'"),
    (["--budgets", "5000"], "argument --budgets: each must be <= the steps of every run (2000), got [5000]"),
    (["--solved-return", "nan"], "argument --solved-return: must be a finite number, got 'nan'"),
    (["--env", "Pendulum-v1"], "argument --solved-return: is needed, since Pendulum-v1 has no reward_threshold"),
    (["--report-only"], "no comparison in"),
]


@pytest.mark.parametrize(
    "extra, message", COMPARISON_REFUSALS, ids=["-".join(e).replace("--", "") for e, _ in COMPARISON_REFUSALS]
)
def test_comparison_refuses_a_bad_value_of_every_option_before_any_work(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.setattr(comparison, "run_all", _no_work)
    monkeypatch.setattr(comparison, "report", _no_work)
    output, file = tmp_path / "cmp", tmp_path / "a_file"
    file.write_text("")
    extra = [str(file) if e == "{file}" else e for e in extra]
    args = ["--output", str(output), "--algos", "tocla", "--seeds", "1", "--steps", "2000", "--eval-freq", "1000"]
    with pytest.raises(SystemExit) as exit_info:
        comparison.main([*args, *extra])
    code = exit_info.value.code
    # argparse's refusals exit with status 2 and print; the others exit with their message
    assert code == 2 or (isinstance(code, str) and message in code)
    if code == 2:
        assert message in capsys.readouterr().err
    assert not output.exists()  # nothing written


def test_stop_training_after_ends_learn_on_time():
    import time

    from stable_baselines3 import A2C

    from sb3_tocla.zoo.callbacks import StopTrainingAfter

    model = A2C("MlpPolicy", "Pendulum-v1", n_steps=8, device="cpu", seed=0)
    start = time.perf_counter()
    model.learn(10**9, callback=StopTrainingAfter(1.5))
    elapsed = time.perf_counter() - start
    assert 1.5 <= elapsed < 4.0 and 0 < model.num_timesteps < 10**6
    for bad in (0, -1.0, math.inf, "10", True):
        with pytest.raises(ValueError, match="seconds must be a number of seconds > 0"):
            StopTrainingAfter(bad)


def test_hyperparameter_overrides_go_to_every_run_and_are_settings(tmp_path):
    settings = {"env": ENV, "steps": 100, "eval_freq": 50, "eval_episodes": 1, "hyperparams": ["bootstrap_time_limits:True"]}
    command = runner._command(settings, "tocla", 0, tmp_path)
    assert command[-2:] == ["--hyperparams", "bootstrap_time_limits:True"]
    assert "--hyperparams" not in runner._command({**settings, "hyperparams": []}, "tocla", 0, tmp_path)
    runner._check_settings(tmp_path, settings)
    with pytest.raises(SystemExit, match=r"hyperparams=\['bootstrap_time_limits:True'\] \(asked \[\]\)"):
        runner._check_settings(tmp_path, {k: v for k, v in settings.items() if k != "hyperparams"})


def test_sb3_algorithms_get_the_zoos_v4_hyperparameters_on_the_v5_tasks(tmp_path):
    import rl_zoo3

    zoo = Path(rl_zoo3.__file__).parent / "hyperparams"
    for algo in ("sac", "ppo"):
        theirs = yaml.safe_load((zoo / f"{algo}.yml").read_text())
        ours = yaml.safe_load((hyperparams_file("tocla").parent / "sb3" / f"{algo}.yml").read_text())
        assert ours == {f"{t}-v5": theirs[f"{t}-v4"] for t in ("Hopper", "Walker2d", "HalfCheetah", "Ant")}
        settings = {"env": "Hopper-v5", "steps": 100, "eval_freq": 50, "eval_episodes": 1}
        command = runner._command(settings, algo, 0, tmp_path)
        assert command[command.index("--conf-file") + 1].endswith(f"sb3/{algo}.yml")
        # elsewhere the Zoo's own file, as its train finds it
        assert "--conf-file" not in runner._command({**settings, "env": "Pendulum-v1"}, algo, 0, tmp_path)
