"""The experiments' commands: the smoke preset end to end, resuming, bad input, and their arithmetic."""

import json

import numpy as np
import pytest

from sb3_tocla.experiments import cli
from sb3_tocla.experiments.layout import ExperimentMismatchError, check_experiment, learn_run_path
from sb3_tocla.experiments.learn import read_learning_run
from sb3_tocla.experiments.paper import ALGORITHMS, TABLE_III
from sb3_tocla.experiments.presets import PRESETS, variant_kwargs
from sb3_tocla.experiments.summary import (
    best_fitness_by_generation,
    select_hyperparameters,
    solved_runs,
    table_iv_rows,
    table_v_rows,
)

FIGURES = [
    "fig3_actor_learning_rate.png",
    "fig4_critic_learning_rate.png",
    "fig5_lambda.png",
    "fig6_fitness_by_generation.png",
    "fig7_best_fitness.png",
    "fig8_return_per_episode.png",
    "fig9_ac_solved_failed.png",
]


def table(path):
    """A Markdown table as its header and rows of cells."""
    lines = [line.strip().strip("|").split("|") for line in path.read_text().splitlines() if line.startswith("|")]
    return [c.strip() for c in lines[0]], [[c.strip() for c in row] for row in lines[2:]]


@pytest.mark.slow
def test_smoke_preset_end_to_end(tmp_path, capsys):
    out = tmp_path / "smoke"
    assert cli.main(["optimise", "--preset", "smoke", "--output", str(out), "--verbose", "0"]) == 0
    assert cli.main(["learn", "--preset", "smoke", "--output", str(out), "--values", "optimised", "--verbose", "0"]) == 0
    assert "learn: 8 runs finished now" in capsys.readouterr().out
    assert cli.main(["report", "--output", str(out)]) == 0

    report = out / "report"
    for name in FIGURES:
        assert (report / name).stat().st_size > 1000, name
    smoke = PRESETS["smoke"]

    header, rows = table(report / "table_iii.md")
    assert header == ["Algorithm", "α_π", "α_c", "λ"]  # noqa: RUF001
    assert [r[0] for r in rows] == [f"{a} (1 runs)" for a in ALGORITHMS]
    assert rows[0][3] == "" and rows[2][3] != ""  # lambda only for FAC and TOCLA
    # the learning runs used the optimisation's selection: the mean of one run's best genome is that genome
    selected = json.loads((out / "learn" / "settings.json").read_text())
    result = json.loads((out / "optimise" / "TOCLA" / "run_00" / "result.json").read_text())
    assert selected["TOCLA"]["kwargs"]["td_lambda"] == pytest.approx(result["best_genome"]["td_lambda"])

    header, rows = table(report / "table_iv.md")
    assert header == ["Generation", *ALGORITHMS]
    assert [r[0] for r in rows] == [str(g) for g in table_iv_rows(smoke.generations)] + ["lowest"]

    header, rows = table(report / "table_v.md")
    assert header == ["Episode", *ALGORITHMS]
    assert [r[0] for r in rows] == ["0", "2"]
    # a cell is the mean ± std over the runs of that episode's return
    returns = np.array([read_learning_run(learn_run_path(out, "FAC", k))["returns"] for k in range(smoke.learning_runs)])
    assert rows[1][3] == f"{returns[:, 2].mean():.0f} ± {returns[:, 2].std():.0f}"
    run = read_learning_run(learn_run_path(out, "AC", 0))
    assert len(run["returns"]) == smoke.learning_episodes and (run["lengths"] == 200).all()  # the smoke env's limit
    assert np.all(np.diff(run["wall_times"]) > 0)

    # run again: everything is there, nothing runs
    capsys.readouterr()
    assert cli.main(["learn", "--preset", "smoke", "--output", str(out), "--values", "optimised", "--verbose", "0"]) == 0
    assert "0 runs finished now, 8 already done" in capsys.readouterr().out
    assert cli.main(["optimise", "--preset", "smoke", "--output", str(out), "--verbose", "0"]) == 0
    assert "0 runs finished now, 4 already done" in capsys.readouterr().out


def test_learn_resumes_a_cut_run_and_report_says_what_is_missing(tmp_path, capsys):
    out = tmp_path / "partial"
    args = ["learn", "--preset", "smoke", "--output", str(out), "--algos", "AC", "TOCLA", "--verbose", "0"]
    assert cli.main(args) == 0
    first = learn_run_path(out, "AC", 0).read_text()
    learn_run_path(out, "TOCLA", 1).unlink()  # as if the process had been killed before this run finished
    capsys.readouterr()
    assert cli.main(args) == 0
    assert "1 runs finished now, 3 already done" in capsys.readouterr().out
    assert learn_run_path(out, "AC", 0).read_text() == first

    assert cli.main(["report", "--output", str(out)]) == 1  # data is missing
    err = capsys.readouterr().err
    assert "CACLA: no learning run (0 of 2)" in err and "AC: no optimisation run (0 of 1)" in err
    assert "TOCLA learning run" not in err
    _, rows = table(out / "report" / "table_v.md")
    assert rows[0][1] != "-" and rows[0][2] == "-"  # AC reported, CACLA missing
    assert (out / "report" / "fig8_return_per_episode.png").exists()
    assert not (out / "report" / "fig3_actor_learning_rate.png").exists()
    learn_run_path(out, "TOCLA", 1).unlink()
    assert cli.main(["report", "--output", str(out)]) == 1
    assert "TOCLA learning run 1: not run" in capsys.readouterr().err
    _, rows = table(out / "report" / "solved.md")
    assert rows[1][1].endswith("of 1")  # TOCLA: the one run left


def test_paper_values_are_table_iii(tmp_path):
    out = tmp_path / "paper"
    assert cli.main(["learn", "--preset", "smoke", "--output", str(out), "--algos", "CACLA", "--verbose", "0"]) == 0
    kwargs = json.loads((out / "learn" / "settings.json").read_text())["CACLA"]["kwargs"]
    assert kwargs == {name: mean for name, (mean, _) in TABLE_III["CACLA"].items()}


def _no_work(*args, **kwargs):
    raise AssertionError("the work started")


# every option of every subcommand, with values it refuses before any work: (arguments, what the message says)
REFUSALS = [
    (["frobnicate"], "argument {optimise,learn,report}: invalid choice: 'frobnicate'"),
    (["learn", "--output", "{file}"], "argument --output: must be a folder (existing or new)"),
    (["report", "--output", "{file}"], "argument --output: must be a folder (existing or new)"),
    (["report"], "holds no experiment (no experiment.json)"),
    (["learn", "--preset", "huge"], "argument --preset: invalid choice: 'huge'"),
    (["learn", "--algos", "PPO"], "argument --algos: unknown algorithm 'PPO': choose from AC, CACLA, FAC, TOCLA"),
    (["optimise", "--algos", "AC", "AC"], "argument --algos: each algorithm once, got AC more than once"),
    (["optimise", "--variant", "mine"], "argument --variant: invalid choice: 'mine'"),
    (["learn", "--kwargs", "{"], "argument --kwargs: must be a JSON object, got '{', which is not valid JSON"),
    (["learn", "--kwargs", "[1]"], "argument --kwargs: must be a JSON object ({...}), got '[1]'"),
    (["learn", "--kwargs", '{"gamma": 7}'], "--kwargs and --variant package make no AC model that runs: ValueError: gamma"),
    (["optimise", "--kwargs", '{"gamma": 7}'], "--kwargs and --variant package make no AC model that runs: ValueError: gamma"),
    (["optimise", "--kwargs", '{"critic_learning_rate": 0.1}'], "make no AC model that runs: ValueError: the genome sets"),
    (["learn", "--seed", "-1"], "argument --seed: must be an integer >= 0, got '-1'"),
    (["optimise", "--workers", "0"], "argument --workers: must be an integer >= 1, got '0'"),
    (["learn", "--workers", "-3"], "argument --workers: must be an integer >= 1, got '-3'"),
    (["learn", "--dask-scheduler", "nonsense"], "argument --dask-scheduler: cannot connect to 'nonsense'"),
    (["learn", "--verbose", "-1"], "argument --verbose: invalid choice: -1"),
    (["learn", "--values", "best"], "argument --values: invalid choice: 'best'"),
    (["learn", "--values", "optimised"], "--values optimised needs every optimisation run of AC"),
    (["learn", "--average", "median"], "argument --average: invalid choice: 'median'"),
    (["report", "--solved-return", "nan"], "argument --solved-return: must be a finite number, got 'nan'"),
]  # --no-prune is a flag: it takes no value


@pytest.mark.parametrize("argv, message", REFUSALS, ids=["-".join(argv).replace("--", "") for argv, _ in REFUSALS])
def test_a_bad_value_of_every_option_is_refused_before_any_work(tmp_path, capsys, monkeypatch, argv, message):
    import sb3_tocla.experiments.learn
    import sb3_tocla.experiments.optimise
    import sb3_tocla.experiments.report

    monkeypatch.setattr(sb3_tocla.experiments.optimise, "run_optimisation", _no_work)
    monkeypatch.setattr(sb3_tocla.experiments.learn, "run_learning", _no_work)
    monkeypatch.setattr(sb3_tocla.experiments.report, "make_report", _no_work)
    output, file = tmp_path / "x", tmp_path / "a_file"
    file.write_text("")
    running = ["--preset", "smoke", "--algos", "AC", "--verbose", "0"] if argv[0] in ("optimise", "learn") else []
    argv = [argv[0], "--output", str(output), *running, *(str(file) if a == "{file}" else a for a in argv[1:])]
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not output.exists()  # nothing written


def test_a_model_error_stops_optimise_and_learn_before_any_run(tmp_path, capsys):
    for command in ("optimise", "learn"):
        out = tmp_path / command
        with pytest.raises(SystemExit) as exit_info:
            cli.main([command, "--preset", "smoke", "--output", str(out), "--algos", "TOCLA", "--kwargs", '{"gamma": 7}'])
        assert exit_info.value.code == 2
        assert "TOCLA model that runs: ValueError: gamma must be a number in [0.0, 1.0], got 7" in capsys.readouterr().err
        assert not out.exists()


def _fails(genome):
    raise ValueError("this genome's run fails")


def test_optimise_exits_1_when_every_evaluation_of_a_study_failed(tmp_path, capsys, monkeypatch):
    # a fitness whose every run fails, in place of the models': the study runs, and finds nothing
    import gega

    run = gega.run
    monkeypatch.setattr(gega, "run", lambda ga, fitness, **kwargs: run(ga, _fails, **kwargs))
    out = tmp_path / "failing"
    assert cli.main(["optimise", "--preset", "smoke", "--output", str(out), "--algos", "AC", "--verbose", "0"]) == 1
    assert "failed: AC/0: every evaluation failed" in capsys.readouterr().err


def test_a_folder_of_another_experiment_is_refused(tmp_path, capsys):
    out = tmp_path / "exp"
    assert cli.main(["learn", "--preset", "smoke", "--output", str(out), "--algos", "AC", "--verbose", "0"]) == 0
    for other in (["--preset", "quick"], ["--preset", "smoke", "--variant", "authors"], ["--preset", "smoke", "--seed", "3"]):
        with pytest.raises(SystemExit):
            cli.main(["learn", *other, "--output", str(out), "--algos", "AC", "--verbose", "0"])
        assert "holds the data of another experiment" in capsys.readouterr().err
    # the same experiment, with other learning values, is refused too
    with pytest.raises(SystemExit):
        cli.main(["learn", "--preset", "smoke", "--output", str(out), "--algos", "AC", "--kwargs", '{"gamma": 0.9}'])
    assert "holds the data of another experiment" in capsys.readouterr().err
    # a folder with other files and no experiment.json
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(ExperimentMismatchError, match="not an experiment folder"):
        check_experiment(stranger, {"preset": "smoke"}, create=True)


def test_variants():
    assert variant_kwargs("package", "TOCLA") == {}
    assert variant_kwargs("authors", "CACLA") == dict(
        bootstrap_time_limits=False, actor_update="episode_replay", critic_update="episode_replay"
    )
    assert variant_kwargs("authors", "FAC") == dict(bootstrap_time_limits=False)
    with pytest.raises(ValueError, match="variant must be one of"):
        variant_kwargs("mine", "AC")


def test_select_hyperparameters_averages_learning_rates_arithmetically_or_in_log_space():
    genomes = [dict(actor_learning_rate=1e-4, td_lambda=0.2), dict(actor_learning_rate=1e-2, td_lambda=0.6)]
    assert select_hyperparameters(genomes) == pytest.approx(dict(actor_learning_rate=5.05e-3, td_lambda=0.4))
    # log space: the geometric mean of the rates; lambda stays arithmetic
    assert select_hyperparameters(genomes, "log") == pytest.approx(dict(actor_learning_rate=1e-3, td_lambda=0.4))
    with pytest.raises(ValueError, match="average must be one of"):
        select_hyperparameters(genomes, "median")
    with pytest.raises(ValueError, match="do not all have the genes"):
        select_hyperparameters([dict(a=1.0), dict(b=1.0)])


def test_table_rows_scale_with_the_preset():
    assert table_iv_rows(400) == [0, 25, 50, 100, 150, 200, 250, 300, 350, 400]
    assert table_iv_rows(12) == [0, 1, 2, 3, 4, 6, 8, 9, 10, 12]
    assert table_v_rows(150) == [0, 9, 19, 29, 39, 49, 59, 69, 79, 89, 99]
    assert table_v_rows(40) == [0, 9, 19, 29, 39]
    assert table_v_rows(3) == [0, 2]


def test_best_fitness_by_generation_carries_the_best_past_an_early_stop():
    stats = [dict(best=9.0), dict(best=7.0), dict(best=7.0), dict(best=4.0)]
    np.testing.assert_array_equal(best_fitness_by_generation(stats, 5), [9, 7, 7, 4, 4, 4])
    np.testing.assert_array_equal(best_fitness_by_generation(stats, 2), [9, 7, 7])


def test_solved_runs_looks_at_the_last_episodes():
    returns = np.array([[-50.0] * 20 + [90.0] * 10, [90.0] * 20 + [-50.0] * 10, [85.0] * 30])
    np.testing.assert_array_equal(solved_runs(returns), [True, False, True])
    np.testing.assert_array_equal(solved_runs(returns, threshold=88.0), [True, False, False])


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_results_as_local_workers(tmp_path, capsys):
    import distributed

    local, dask = tmp_path / "local", tmp_path / "dask"
    args = ["--preset", "smoke", "--algos", "TOCLA", "--verbose", "0"]
    for command in ("optimise", "learn"):
        assert cli.main([command, *args, "--output", str(local)]) == 0
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster:
        for command in ("optimise", "learn"):
            assert cli.main([command, *args, "--output", str(dask), "--dask-scheduler", cluster.scheduler_address]) == 0
    for k in range(PRESETS["smoke"].learning_runs):
        ours = read_learning_run(learn_run_path(dask, "TOCLA", k))["returns"]
        np.testing.assert_array_equal(ours, read_learning_run(learn_run_path(local, "TOCLA", k))["returns"])
    results = [json.loads((d / "optimise" / "TOCLA" / "run_00" / "result.json").read_text()) for d in (local, dask)]
    assert results[0]["best_genome"] == results[1]["best_genome"]
    assert results[0]["generations"] == results[1]["generations"]


def test_the_command_is_installed_with_its_subcommands():
    import subprocess
    import sys

    command = [sys.executable, "-m", "sb3_tocla.experiments"]
    done = subprocess.run([*command, "--help"], capture_output=True, text=True, check=True)
    assert "{optimise,learn,report}" in done.stdout
    done = subprocess.run([*command, "learn", "--help"], capture_output=True, text=True, check=True)
    assert "--values {paper,optimised}" in done.stdout and "--dask-scheduler" in done.stdout


@pytest.mark.parametrize("folder", ["paper-bootstrapped", "paper-authors", "paper-terminal", "quick"])
def test_the_committed_results_make_the_committed_tables(tmp_path, folder):
    import shutil
    from pathlib import Path

    source = Path(__file__).resolve().parent.parent / "results" / folder
    copy = tmp_path / folder
    shutil.copytree(source, copy, ignore=shutil.ignore_patterns("report"))
    cli.main(["report", "--output", str(copy)])
    names = ["table_v.md", "table_v_vs_paper.md", "solved.md"]
    if (source / "optimise").exists():
        names += ["table_iii.md", "table_iii_vs_paper.md", "table_iv.md"]
    for name in names:
        assert (copy / "report" / name).read_text() == (source / "report" / name).read_text(), name


def test_a_failing_run_is_recorded_and_the_others_go_on(tmp_path, capsys, monkeypatch):
    import sb3_tocla.experiments.learn

    learning_run = sb3_tocla.experiments.learn.learning_run

    def fails_with_seed_0(algo, kwargs, seed, *args):
        if seed == 0:
            raise ValueError("run 0 fails")
        return learning_run(algo, kwargs, seed, *args)

    monkeypatch.setattr(sb3_tocla.experiments.learn, "learning_run", fails_with_seed_0)
    out = tmp_path / "failing"
    argv = ["learn", "--preset", "smoke", "--output", str(out), "--algos", "AC", "--verbose", "0"]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert "failed: AC/0: ValueError: run 0 fails" in err and "AC/1" not in err
    assert "run 0 fails" in learn_run_path(out, "AC", 0).with_name("run_00.error.txt").read_text()
    assert learn_run_path(out, "AC", 1).exists()
    assert cli.main(["report", "--output", str(out)]) == 1
    assert "AC learning run 0: failed (ValueError" in capsys.readouterr().err
