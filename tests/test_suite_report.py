"""The suite's report: its arithmetic, and the tables and aggregates it makes from run folders."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from sb3_tocla.zoo import layout
from sb3_tocla.zoo import suite as suite_tasks
from sb3_tocla.zoo.curves import eval_at, eval_within, wall_time_at
from sb3_tocla.zoo.suite_report import (
    headline_table,
    machines_cell,
    normalised,
    seeds_table,
    suite_report,
    t_interval,
)


def test_eval_at_takes_the_last_evaluation_within_the_budget():
    steps, returns = np.array([100, 200, 300]), np.array([1.0, 2.0, 3.0])
    assert eval_at(steps, returns, 250) == 2.0 and eval_at(steps, returns, 300) == 3.0
    assert math.isnan(eval_at(steps, returns, 50))


def test_normalised_scores_put_random_at_0_and_the_reference_at_1():
    for env in suite_tasks.SUITE:
        assert normalised(suite_tasks.RANDOM_SCORES[env], env) == 0.0
        assert normalised(suite_tasks.REFERENCE_SCORES[env], env) == pytest.approx(1.0)
    assert suite_tasks.REFERENCE_SCORES["Pendulum-v1"] == -200.0  # solved, where the suite says so
    assert suite_tasks.REFERENCE_SCORES["Hopper-v5"] == suite_tasks.PUBLISHED["Hopper-v5"]["sac"][0]


def test_t_interval():
    values = np.array([[1.0, 10.0], [3.0, 10.0], [5.0, 13.0]])
    mean, half = t_interval(values)
    assert mean.tolist() == [3.0, 11.0]
    assert half[0] == pytest.approx(stats.t.ppf(0.975, 2) * 2.0 / math.sqrt(3))
    assert t_interval(values[:1])[1].tolist() == [0.0, 0.0]


def test_wall_time_at_interpolates_between_episode_ends():
    times = wall_time_at(np.array([0, 50, 100, 150]), np.array([100, 200]), np.array([2.0, 6.0]))
    assert times.tolist() == [0.0, 1.0, 2.0, 4.0]


def test_eval_within_takes_the_last_evaluation_within_the_seconds():
    seconds, returns = np.array([10.0, 20.0, 30.0]), np.array([1.0, 2.0, 3.0])
    assert eval_within(seconds, returns, 25.0) == 2.0 and eval_within(seconds, returns, 30.0) == 3.0
    assert math.isnan(eval_within(seconds, returns, 5.0))


def _fake_run(folder, env, algo, seed, finals, steps_per_s=1000.0, steps=None):
    # a finished run as the comparison records it: run.json, the Monitor file and evaluations.npz (steps: the task's
    # budget unless given)
    run = layout.run_folder(folder, seed, algo)
    log = run / f"{env}_1"
    log.mkdir(parents=True)
    budget = steps or suite_tasks.SUITE[env]
    evals = np.arange(1, budget // suite_tasks.eval_freq(env) + 1) * suite_tasks.eval_freq(env)
    results = np.linspace(finals / 2, finals, len(evals))[:, None].repeat(2, axis=1)
    np.savez(log / "evaluations.npz", timesteps=evals, results=results, ep_lengths=np.ones_like(results))
    lengths = [budget // 4] * 4
    rows = "".join(f"{-1.0},{n},{(k + 1) * 10.0}\n" for k, n in enumerate(lengths))
    (log / "0.monitor.csv").write_text('#{"t_start": 0, "env_id": "x"}\nr,l,t\n' + rows)
    record = {"algo": algo, "seed": seed, "env": env, "steps": budget, "wall_time_s": budget / steps_per_s}
    (run / "run.json").write_text(json.dumps({**record, "steps_per_s": steps_per_s}))


def test_the_report_of_two_tasks(tmp_path):
    finals = {
        ("Pendulum-v1", "tocla"): [-400.0, -300.0],
        ("Pendulum-v1", "stream_ac"): [-200.0, -250.0],
        ("HalfCheetah-v5", "tocla"): [3000.0, 4000.0],
        ("HalfCheetah-v5", "stream_ac"): [2000.0, 1000.0],
        ("Pendulum-v1", "tocla_paper"): [-1200.0],
    }
    for (env, algo), values in finals.items():
        for seed, final in enumerate(values):
            _fake_run(tmp_path / env, env, algo, seed, final, steps_per_s=1000.0 * (seed + 1))
    summary = suite_report(tmp_path, reps=100)
    report = (tmp_path / "benchmark.md").read_text()

    # each task's table: the evaluation at 10%, 50% and 100% of the budget, mean ± std over seeds
    def cells(values):  # at 10%, 50% and 100%: the 2nd, 10th and 20th of 20 evaluations, from final / 2 to final
        curves = [np.linspace(v / 2, v, 20) for v in values]
        return " | ".join(
            f"{np.mean([c[k] for c in curves]):,.0f} ± {np.std([c[k] for c in curves]):,.0f}" for k in (1, 9, 19)
        )

    # steps/s: the median of 1,000 and 2,000; wall time per run: the median of budget / steps/s
    assert f"| TOCLA | 2 | {cells([-400.0, -300.0])} | 1,500 | 75 |" in report
    assert f"| StreamAC | 2 | {cells([2000.0, 1000.0])} | 1,500 | 750 |" in report
    assert summary["tasks"]["Pendulum-v1"]["tocla"]["evaluation"][100_000] == [-400.0, -300.0]
    assert summary["tasks"]["HalfCheetah-v5"]["tocla"]["steps_per_s"] == [1000.0, 2000.0]
    assert "SAC 9,536 (HalfCheetah-v3, 1,000,000 steps)" in report
    # the aggregates: rliable's IQM of the normalised final scores (2 tasks x 2 seeds: the middle two of four)
    tocla = sorted(normalised(v, env) for (env, algo), vs in finals.items() if algo == "tocla" for v in vs)
    iqm = summary["aggregates"]["metrics"]["tocla"]["iqm"]
    assert iqm[0] == pytest.approx(np.mean(tocla[1:3])) and iqm[1] <= iqm[0] <= iqm[2]
    assert summary["aggregates"]["tasks"] == ["Pendulum-v1", "HalfCheetah-v5"]
    assert "aggregates_most_seeds" not in summary  # every task has both seeds
    # each algorithm's rows for its docs page: at 10%, 50%, 100%, the seeds solved, the paper's settings, the Zoo's
    page = (tmp_path / "algorithms" / "tocla.md").read_text().splitlines()
    assert (
        page[2]
        == f"| Pendulum-v1 (100k) | 2 | {cells([-400.0, -300.0])} | 0 of 2 (>= -200) | -1,200 | -172 (100k) / -157 (20k) |"
    )
    assert page[3] == f"| HalfCheetah-v5 (1M) | 2 | {cells([3000.0, 4000.0])} | - | - | 5,819 (1M) / 9,536 (1M) |"
    assert not (tmp_path / "algorithms" / "tocla_paper.md").exists()
    stream_ac = (tmp_path / "algorithms" / "stream_ac.md").read_text().splitlines()
    assert "paper" not in stream_ac[0] and stream_ac[3].endswith(" | - | 5,819 (1M) / 9,536 (1M) |")
    assert "| Pendulum-v1 (100k) | - | - | - | -400 / -300 | -200 / -250 |" in (tmp_path / "seeds.md").read_text()
    for picture in ("curves.png", "wall_clock.png", "aggregates.png"):
        assert (tmp_path / picture).stat().st_size > 10_000


def test_a_run_that_ended_at_the_budget_has_no_figure_at_the_long_runs_end(tmp_path):
    # Hopper-v5's runs of ours go on to 3M steps; a run beside them that stopped at the 1M budget shows "-" at 3M,
    # not its 1M evaluation again
    env = "Hopper-v5"
    _fake_run(tmp_path / env, env, "tocla", 0, 2000.0, steps=suite_tasks.run_steps(env))
    _fake_run(tmp_path / env, env, "tocla_paper", 0, 800.0)
    summary = suite_report(tmp_path, reps=100)
    report = (tmp_path / "benchmark.md").read_text()
    assert "evaluation at 3,000,000" in report
    paper = next(line for line in report.splitlines() if line.startswith("| TOCLA (paper"))
    curve = np.linspace(400.0, 800.0, 20)  # its 20 evaluations: at 100k, 500k and 1M the 2nd, 10th and 20th
    assert paper.split(" | ")[2:6] == [f"{curve[1]:,.0f}", f"{curve[9]:,.0f}", "800", "-"]
    figures = summary["tasks"][env]
    assert math.isnan(figures["tocla_paper"]["evaluation"][3_000_000][0])
    assert figures["tocla"]["evaluation"][3_000_000] == [2000.0]


def test_the_aggregates_are_also_made_on_the_tasks_with_the_most_seeds(tmp_path):
    # every task has seed 0, two of the three seed 1 too: the aggregates over all three use one seed, and a second
    # set over the two tasks uses both
    finals = {"Pendulum-v1": [-400.0, -300.0], "HalfCheetah-v5": [3000.0, 4000.0], "Hopper-v5": [1000.0]}
    for env, values in finals.items():
        for algo in ("tocla", "stream_ac"):
            for seed, final in enumerate(values):
                _fake_run(tmp_path / env, env, algo, seed, final)
    summary = suite_report(tmp_path, reps=100)
    assert summary["aggregates"]["seeds"] == 1 and len(summary["aggregates"]["tasks"]) == 3
    more = summary["aggregates_most_seeds"]
    assert more["seeds"] == 2 and more["tasks"] == ["Pendulum-v1", "HalfCheetah-v5"]
    tocla = sorted(normalised(v, env) for env in more["tasks"] for v in finals[env])
    assert more["metrics"]["tocla"]["iqm"][0] == pytest.approx(np.mean(tocla[1:3]))
    report = (tmp_path / "benchmark.md").read_text()
    assert "on 2 tasks (Pendulum-v1, HalfCheetah-v5), 2 seeds each" in report
    assert "on 3 tasks (Pendulum-v1, Hopper-v5, HalfCheetah-v5), 1 seed each" in report


def _figures(evaluation: dict[int, list[float]]) -> dict:
    return {"evaluation": evaluation}


def test_the_headline_bolds_what_solved_at_every_seed_or_the_best_mean_and_adds_the_long_runs_row():
    nan = math.nan
    summary = {
        "tasks": {
            "LunarLanderContinuous-v3": {  # solved: >= 200 at every seed
                "tocla": _figures({500_000: [210.0, 190.0]}),
                "stream_ac": _figures({500_000: [205.0, 251.0]}),
                "ac": _figures({500_000: [230.0]}),
                "tocla_paper": _figures({500_000: [300.0]}),  # not a column: the recipe's five only
            },
            "Hopper-v5": {  # no threshold: the best mean; the long runs' row, with the run cut short left out
                "tocla": _figures({1_000_000: [1000.0, 2000.0], 3_000_000: [3000.0, nan]}),
                "fac": _figures({1_000_000: [1600.0], 3_000_000: [2000.0]}),
            },
        }
    }
    lines = headline_table(summary)
    assert (
        lines[0] == "| task (budget) | seeds | AC | CACLA | FAC | TOCLA | StreamAC | published: RL Zoo PPO / SAC (one run) |"
    )
    published = "271 (v2, 1M) / 260 (v2, 500k)"
    assert lines[2] == f"| LunarLanderContinuous-v3 (500k) | 1-2 | **230** | - | - | 200 ± 10 | **228 ± 23** | {published} |"
    assert lines[3] == "| Hopper-v5 (1M) | 1-2 | - | - | **1,600** | 1,500 ± 500 | - | 2,410 (v3, 1M) / 2,326 (v3, 1M) |"
    assert lines[4] == "| Hopper-v5 (3M) | 1 | - | - | 2,000 | **3,000** | - | stream AC(lambda): 2,173 (v4) |"
    assert len(lines) == 5
    # summary.json read back: its budgets are strings
    as_json = json.loads(json.dumps(summary))
    assert headline_table(as_json) == lines


def test_the_seeds_table_shows_each_seeds_final_in_seed_order():
    nan = math.nan
    summary = {
        "tasks": {
            "Pendulum-v1": {
                "tocla": {"seeds": [0, 2], "evaluation": {100_000: [-400.0, -300.0]}},
                "ac": {"seeds": [1], "evaluation": {100_000: [-1234.4]}},
                "tocla_paper": {"seeds": [0], "evaluation": {100_000: [-999.0]}},  # not a column
            },
            "Hopper-v5": {  # the long runs' row too; a run cut short before 3M is a "-"
                "fac": {"seeds": [0, 1], "evaluation": {1_000_000: [1600.0, 900.0], 3_000_000: [2000.0, nan]}},
            },
        }
    }
    lines = seeds_table(summary)
    assert lines[0] == "Final evaluation of each seed (seed 0 / seed 1 / seed 2):"
    assert lines[2] == "| task (budget) | AC | CACLA | FAC | TOCLA | StreamAC |"
    assert lines[4] == "| Pendulum-v1 (100k) | - / -1,234 / - | - | - | -400 / - / -300 | - |"
    assert lines[5] == "| Hopper-v5 (1M) | - | - | 1,600 / 900 / - | - | - |"
    assert lines[6] == "| Hopper-v5 (3M) | - | - | 2,000 / - / - | - | - |"
    assert len(lines) == 7
    assert seeds_table(json.loads(json.dumps(summary))) == lines


def test_the_readme_headline_is_the_reports():
    # the README's benchmark table is results/benchmark/headline.md, which is the committed summary's
    root = Path(__file__).resolve().parent.parent
    readme = (root / "README.md").read_text()
    begin, end = "<!-- headline: results/benchmark/headline.md -->\n", "<!-- /headline -->"
    assert begin in readme and end in readme
    block = readme[readme.index(begin) + len(begin) : readme.index(end)]
    headline = (root / "results" / "benchmark" / "headline.md").read_text()
    summary = json.loads((root / "results" / "benchmark" / "summary.json").read_text())
    assert headline.splitlines() == headline_table(summary), "headline.md is not the summary's: make benchmark-report"
    assert block == headline, "the README's headline table is not results/benchmark/headline.md: make benchmark-report"


def test_the_report_needs_a_finished_run(tmp_path):
    with pytest.raises(SystemExit, match="no finished run"):
        suite_report(tmp_path)


def _fake_wall_clock_run(folder, env, algo, seed, seconds, steps_per_s, machine=None):
    # an SB3 run stopped by its clock: 6 episodes of 5,000 steps, one every 5 s from 1 s on (its clock starts
    # with training, after its Monitor's), an evaluation at each end
    run = folder / "runs" / f"seed_{seed}" / algo
    log = run / f"{env}_1"
    log.mkdir(parents=True)
    evals = np.arange(1, 7) * 5_000
    results = (np.arange(1, 7) * 100.0 + seed)[:, None].repeat(2, axis=1)
    np.savez(log / "evaluations.npz", timesteps=evals, results=results, ep_lengths=np.ones_like(results))
    rows = "".join(f"-1.0,5000,{(k + 1) * 5.0 + 1.0}\n" for k in range(6))
    (log / "0.monitor.csv").write_text('#{"t_start": 0, "env_id": "x"}\nr,l,t\n' + rows)
    record = {"algo": algo, "seed": seed, "env": env, "steps": 1_000_000, "seconds": seconds, "steps_run": 30_000}
    record.update(wall_time_s=31.0, steps_per_s=steps_per_s, **({"machine": {"cpu": machine}} if machine else {}))
    (run / "run.json").write_text(json.dumps(record))
    (folder / "comparison.json").write_text(json.dumps({"env": env, "seconds": seconds}))


def test_the_report_sets_sb3s_wall_clock_runs_beside_ours_at_their_seconds(tmp_path):
    env = "HalfCheetah-v5"
    for seed, final in enumerate([3000.0, 4000.0]):
        # ours: 4 episodes of 250,000 steps, one every 10 s, an evaluation every 50,000 steps
        _fake_run(tmp_path / env, env, "tocla", seed, final)
        _fake_wall_clock_run(tmp_path / env / "wall-clock" / "sac", env, "sac", seed, 30.0, steps_per_s=900.0 + seed)
    summary = suite_report(tmp_path, reps=100)
    report = (tmp_path / "benchmark.md").read_text()
    assert "ran 30 s a run" in report
    # in 30 s ours reached 750,000 steps, its 15th evaluation (at 2 s an evaluation) the last within them
    within = [np.linspace(v / 2, v, 20)[14] for v in (3000.0, 4000.0)]
    row = f"| TOCLA | 2 | {np.mean(within):,.0f} ± {np.std(within):,.0f} | 750,000 | 1,000 | not recorded (0, 1) |"
    assert row in report
    # SAC's last evaluations (600 and 601, the last at 31 s on its Monitor's clock, made within its own 30 s) and its
    # steps, from the Monitor
    assert "| SAC | 2 | 600 ± 0 | 30,000 | 900 | not recorded (0, 1) |" in report
    assert "did not all run on one machine" not in report
    figures = summary["wall_clock"][env]
    assert figures["seconds"] == 30.0 and figures["sac"]["evaluation"] == [600.0, 601.0]
    assert figures["tocla"]["steps"] == [750_000.0, 750_000.0]
    assert (tmp_path / "wall_clock.png").stat().st_size > 10_000


def test_the_wall_clock_table_says_when_its_runs_ran_on_different_machines(tmp_path):
    env = "Hopper-v5"
    for seed in (0, 1):
        _fake_run(tmp_path / env, env, "tocla", seed, 2000.0, steps=1_000_000)
        machine = "AMD EPYC" if seed == 1 else None  # seed 0 from before run.json recorded its machine
        _fake_wall_clock_run(tmp_path / env / "wall-clock" / "ppo", env, "ppo", seed, 30.0, 300.0, machine=machine)
    summary = suite_report(tmp_path, reps=100)
    report = (tmp_path / "benchmark.md").read_text()
    assert "| PPO | 2 | 600 ± 0 | 30,000 | 300 | not recorded (0); AMD EPYC (1) |" in report
    assert "These runs did not all run on one machine (or some did not record it)" in report
    assert summary["wall_clock"][env]["ppo"]["machines"] == [None, "AMD EPYC"]
    runs = [{"seed": 3, "machine": "B"}, {"seed": 1, "machine": "A"}, {"seed": 4, "machine": "B"}]
    assert machines_cell(runs) == "B (3, 4); A (1)"
