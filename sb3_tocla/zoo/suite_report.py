"""
The report of the continuous-control suite (docs/benchmark.md), from the finished runs of
``python -m sb3_tocla.zoo.comparison --suite``: a table per task next to the published figures,
learning curves against steps and against wall-clock seconds, and the aggregates across tasks the
field reports (normalised scores, interquartile mean with stratified-bootstrap intervals, performance
profiles), computed by the ``rliable`` library.

Written into the suite's folder: ``benchmark.md`` (the tables), ``headline.md`` (the README's
table), ``seeds.md`` (every seed's final evaluation), ``curves.png``, ``wall_clock.png``,
``aggregates.png`` and ``summary.json``. The arithmetic of a row (the normalised score, a t
interval; the evaluations at a budget of steps or of seconds, in :mod:`sb3_tocla.zoo.curves`) is in
small functions with no plotting in them. The runs are read through :mod:`sb3_tocla.zoo.layout`.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_tocla.zoo import ALGORITHMS
from sb3_tocla.zoo import suite as suite_tasks
from sb3_tocla.zoo.curves import eval_at, eval_within
from sb3_tocla.zoo.layout import ALGOS, PAPER_VARIANTS, json_default, label, load_runs, read_settings, wall_clock_folder

__all__ = [
    "headline_table",
    "machines_cell",
    "normalised",
    "seeds_table",
    "suite_report",
    "t_interval",
]

#: the confidence of the curves' intervals and of the aggregates' bootstrap intervals
CONFIDENCE = 0.95


def normalised(score: float, env: str) -> float:
    """
    A task's score on a common scale: 0 for uniformly random actions, 1 for the task's reference
    (:data:`~sb3_tocla.zoo.suite.REFERENCE_SCORES`: the solved return, or SAC's published figure).

    :param score: a return on ``env``
    :param env: a task of the suite
    """
    low, high = suite_tasks.RANDOM_SCORES[env], suite_tasks.REFERENCE_SCORES[env]
    return (score - low) / (high - low)


def t_interval(values: np.ndarray, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """
    The mean over the first axis (the seeds) and the half-width of Student's t interval around it
    (0 with one seed: no interval).

    :param values: shape (seeds, ...)
    :param confidence: the interval's confidence
    :return: (mean, half-width), each of shape ``values.shape[1:]``
    """
    from scipy import stats

    values = np.asarray(values, dtype=float)
    mean = values.mean(axis=0)
    n = values.shape[0]
    if n < 2:
        return mean, np.zeros_like(mean)
    quantile = stats.t.ppf(0.5 + confidence / 2, n - 1)
    return mean, quantile * values.std(axis=0, ddof=1) / math.sqrt(n)


def _cell(values: Sequence[float], digits: int = 0) -> str:
    values = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    if values.size == 0:
        return "-"
    if values.size == 1:
        return f"{values[0]:,.{digits}f}"
    return f"{values.mean():,.{digits}f} ± {values.std():,.{digits}f}"


def _task_table(env: str, runs: dict[str, list[dict[str, Any]]]) -> tuple[list[str], dict[str, Any]]:
    # the task's table (markdown lines) and its figures
    budget = suite_tasks.SUITE[env]
    budgets = [budget // 10, budget // 2, budget]
    longest = max(int(r["eval_steps"][-1]) for algo_runs in runs.values() for r in algo_runs)
    if suite_tasks.run_steps(env) > budget and longest > budget:
        # the long runs' column, where they went past the budget
        budgets.append(suite_tasks.run_steps(env))
    header = ["algorithm", "seeds", *[f"evaluation at {b:,}" for b in budgets], "steps/s (median)", "wall time per run (s)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    figures: dict[str, Any] = {}
    for algo, algo_runs in runs.items():
        # a run that ended before a budget has no figure there (not its last evaluation again)
        finals = {
            b: [eval_at(r["eval_steps"], r["eval_returns"], b) if b <= r["steps"] else math.nan for r in algo_runs]
            for b in budgets
        }
        steps_per_s = [r["steps_per_s"] for r in algo_runs]
        wall = [r["wall_time_s"] for r in algo_runs]
        figures[algo] = dict(
            seeds=[r["seed"] for r in algo_runs], evaluation=finals, steps_per_s=steps_per_s, wall_time_s=wall
        )
        cells = [label(algo), str(len(algo_runs)), *[_cell(finals[b]) for b in budgets]]
        cells += [f"{np.median(steps_per_s):,.0f}", f"{np.median(wall):,.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    published = []
    zoo = suite_tasks.PUBLISHED.get(env, {})
    if zoo:
        listed = ", ".join(
            f"{a.upper()} {score:,.0f} ({version}, {steps:,} steps)" for a, (score, version, steps) in zoo.items()
        )
        published.append(f"the RL Zoo's (one run each): {listed}")
    if env in suite_tasks.STREAM_AC_REFERENCE:
        score, version = suite_tasks.STREAM_AC_REFERENCE[env]
        published.append(f"stream AC(lambda)'s: {score:,.0f} ({version}, steps not stated)")
    if published:
        lines += ["", "Published figures, " + "; ".join(published) + "."]
    return lines, figures


def _wall_clock_runs(output: Path, env: str) -> tuple[dict[str, list[dict[str, Any]]], float]:
    # the finished wall-clock runs of SB3's algorithms on a task (comparison --suite --wall-clock), and their seconds
    runs, seconds = {}, 0.0
    for algo in suite_tasks.WALL_CLOCK_EVAL_FREQ:
        folder = wall_clock_folder(output, env, algo)
        settings = read_settings(folder)
        if settings is not None and (algo_runs := load_runs(folder, env, algo)):
            runs[algo] = algo_runs
            seconds = max(seconds, float(settings["seconds"]))
    return runs, seconds


def _wall_clock_table(
    ours: dict[str, list[dict[str, Any]]], sb3: dict[str, list[dict[str, Any]]], seconds: float
) -> tuple[list[str], dict[str, Any]]:
    # ours and SB3's at the wall time SB3's runs had: the last evaluation within it, the steps reached. SB3's runs
    # were stopped by their clock, which starts with training, a few seconds after their Monitor's: each of their
    # evaluations was made within their seconds, and their last one counts
    header = ["algorithm", "seeds", f"evaluation within {seconds:,.0f} s", f"steps in {seconds:,.0f} s (median)",
              "steps/s (median)", "machine (seeds)"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    figures: dict[str, Any] = {"seconds": seconds}
    for algo, algo_runs in {**ours, **sb3}.items():
        cutoff = math.inf if algo in sb3 else seconds
        returns = [eval_within(r["eval_wall_s"], r["eval_returns"], cutoff) for r in algo_runs]
        steps = [
            float(np.interp(cutoff, np.concatenate([[0.0], r["monitor_times"]]), np.concatenate([[0], r["monitor_steps"]])))
            for r in algo_runs
        ]
        rates = [r["steps_per_s"] for r in algo_runs]
        machines = [r["machine"] for r in algo_runs]
        figures[algo] = {"seeds": [r["seed"] for r in algo_runs], "evaluation": returns, "steps": steps, "machines": machines}
        cells = [label(algo), str(len(algo_runs)), _cell(returns)]
        cells += [f"{np.median(steps):,.0f}", f"{np.median(rates):,.0f}", machines_cell(algo_runs)]
        lines.append("| " + " | ".join(cells) + " |")
    if len({r["machine"] for algo_runs in {**ours, **sb3}.values() for r in algo_runs}) > 1:
        note = "These runs did not all run on one machine (or some did not record it): their seconds compare machines too."
        lines += ["", note]
    return lines, figures


def machines_cell(runs: Sequence[dict[str, Any]]) -> str:
    """
    Which machine each run ran on, for a table's cell: ``AMD EPYC (2); not recorded (0, 1)``.

    :param runs: the runs, each with its ``seed`` and ``machine`` (the CPU's model name, None where its run.json does
        not record it)
    :return: each machine with its seeds, in the order of the runs
    """
    seeds: dict[str, list[str]] = {}
    for run in runs:
        seeds.setdefault(run["machine"] or "not recorded", []).append(str(run["seed"]))
    return "; ".join(f"{machine} ({', '.join(s)})" for machine, s in seeds.items())


def _steps(steps: int) -> str:
    # a budget in a table: 100k, 1M, 5M
    return f"{steps // 1_000_000}M" if steps % 1_000_000 == 0 else f"{steps // 1000:,}k"


def _algorithm_table(algo: str, summary: dict[str, Any]) -> list[str]:
    # one algorithm of ours across the tasks: its evaluations, the seeds that solved, its row with the paper's
    # settings, and the RL Zoo's published PPO and SAC
    # (the paper's settings: of the paper's four only)
    paper_settings = f"{algo}_paper" in PAPER_VARIANTS
    header = ["task (budget)", "seeds", "evaluation at 10%", "at 50%", "at the budget", "seeds solved",
              *(["with the paper's settings"] if paper_settings else []), "RL Zoo PPO / SAC (published)"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for env, figures in summary["tasks"].items():
        if algo not in figures:
            continue
        budget = suite_tasks.SUITE[env]
        evaluation = figures[algo]["evaluation"]
        finals = evaluation[budget]
        solved = (
            f"{sum(v >= suite_tasks.SOLVED[env] for v in finals)} of {len(finals)} (>= {suite_tasks.SOLVED[env]:,.0f})"
            if env in suite_tasks.SOLVED
            else "-"
        )
        paper = figures.get(f"{algo}_paper")
        zoo = suite_tasks.PUBLISHED.get(env, {})
        published = " / ".join(f"{zoo[a][0]:,.0f} ({_steps(zoo[a][2])})" if a in zoo else "-" for a in ("ppo", "sac"))
        cells = [f"{env} ({_steps(budget)})", str(len(finals)), _cell(evaluation[budget // 10]),
                 _cell(evaluation[budget // 2]), _cell(finals), solved]  # fmt: skip
        if paper_settings:
            cells.append(_cell(paper["evaluation"][budget]) if paper else "-")
        cells.append(published)
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _bold_where(means: dict[str, float], solved: dict[str, bool] | None) -> set[str]:
    # the headline's bold cells: solved at every seed where the task has a threshold, else the best mean
    if solved is not None:
        return {algo for algo, ok in solved.items() if ok}
    finite = {algo: m for algo, m in means.items() if not math.isnan(m)}
    return {max(finite, key=finite.get)} if finite else set()


def _row_budgets(env: str, evaluation: dict[str, dict[int, Any]]) -> list[int]:
    # a task's rows in the summary tables: its budget, and the long runs' end where a run of ours reached it
    budget, steps = suite_tasks.SUITE[env], suite_tasks.run_steps(env)
    return [budget] + ([steps] if steps > budget and any(steps in e for e in evaluation.values()) else [])


def headline_table(summary: dict[str, Any]) -> list[str]:
    """
    The suite's summary table (the README's headline): per task, the final evaluation of each of our
    algorithms with the recipe, mean ± std over its seeds, at the budget (and for the long runs at
    their end too), next to the RL Zoo's published PPO and SAC (and stream AC(lambda)'s figure).
    Bold: solved at every seed, or the best mean of ours on a row with no threshold.

    :param summary: the summary :func:`suite_report` makes (or its ``summary.json``, read back)
    :return: the table's markdown lines
    """
    ours = list(ALGORITHMS)
    header = ["task (budget)", "seeds", *[label(a) for a in ours], "published: RL Zoo PPO / SAC (one run)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for env, figures in summary["tasks"].items():
        budget = suite_tasks.SUITE[env]
        # the evaluations by budget (the keys of summary.json are strings)
        evaluation = {a: {int(b): v for b, v in figures[a]["evaluation"].items()} for a in ours if a in figures}
        for b in _row_budgets(env, evaluation):
            values = {a: [v for v in e.get(b, []) if not math.isnan(v)] for a, e in evaluation.items()}
            means = {a: float(np.mean(v)) if v else math.nan for a, v in values.items()}
            threshold = suite_tasks.SOLVED.get(env) if b == budget else None
            solved = None if threshold is None else {a: bool(v) and min(v) >= threshold for a, v in values.items()}
            bold = _bold_where(means, solved)
            counts = sorted({len(v) for v in values.values() if v})
            seeds = "-" if not counts else str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
            cells = [f"{env} ({_steps(b)})", seeds]
            for algo in ours:
                cell = _cell(values[algo]) if algo in values else "-"
                cells.append(f"**{cell}**" if algo in bold else cell)
            if b == budget:
                zoo = suite_tasks.PUBLISHED.get(env, {})
                published = " / ".join(
                    f"{zoo[a][0]:,.0f} ({zoo[a][1].rsplit('-', 1)[1]}, {_steps(zoo[a][2])})" if a in zoo else "-"
                    for a in ("ppo", "sac")
                )
                cells.append(published if zoo else "")
            else:
                score, version = suite_tasks.STREAM_AC_REFERENCE.get(env, (math.nan, ""))
                cells.append(f"stream AC(lambda): {score:,.0f} ({version.rsplit('-', 1)[1]})" if version else "")
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def seeds_table(summary: dict[str, Any]) -> list[str]:
    """
    The final evaluation of every seed, one cell per task and algorithm of ours with the recipe: the
    seeds' values in seed order (``-`` for a seed that has not finished, one ``-`` for an algorithm
    with none), at the budget and, for the long runs, at their end. The headline's mean ± std hides
    how far apart the seeds are; this shows it.

    :param summary: the summary :func:`suite_report` makes (or its ``summary.json``, read back)
    :return: the table's markdown lines
    """
    ours = list(ALGORITHMS)
    seeds = sorted({s for figures in summary["tasks"].values() for a in ours if a in figures for s in figures[a]["seeds"]})
    header = ["task (budget)", *[label(a) for a in ours]]
    lines = [
        f"Final evaluation of each seed ({' / '.join(f'seed {s}' for s in seeds)}):",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for env, figures in summary["tasks"].items():
        by_seed = {
            a: {int(b): dict(zip(figures[a]["seeds"], values, strict=True)) for b, values in figures[a]["evaluation"].items()}
            for a in ours
            if a in figures
        }
        for b in _row_budgets(env, by_seed):
            cells = [f"{env} ({_steps(b)})"]
            for algo in ours:
                values = by_seed.get(algo, {}).get(b, {})
                shown = [values.get(s, math.nan) for s in seeds]
                if all(math.isnan(v) for v in shown):
                    cells.append("-")  # not run on this task
                else:
                    cells.append(" / ".join("-" if math.isnan(v) else f"{v:,.0f}" for v in shown))
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def _aggregates(
    finals: dict[str, dict[str, list[float]]], envs: list[str], reps: int, seed: int
) -> tuple[dict[str, Any], dict[str, np.ndarray] | None, list[str]]:
    # rliable's aggregates of the normalised final scores, over the tasks where every algorithm has the same seeds
    try:
        from rliable import library as rly
        from rliable import metrics
    except ImportError:
        warnings.warn("the aggregates need rliable: pip install 'sb3-tocla[benchmark]'", stacklevel=2)
        return {}, None, envs

    algos = [a for a in finals if all(env in finals[a] for env in envs)]
    if not algos:
        return {}, None, envs
    n = min(len(finals[a][env]) for a in algos for env in envs)
    if n == 0:
        return {}, None, envs
    scores = {a: np.array([[normalised(finals[a][env][i], env) for env in envs] for i in range(n)]) for a in algos}

    def aggregate(x: np.ndarray) -> np.ndarray:
        return np.array(
            [
                metrics.aggregate_iqm(x),
                metrics.aggregate_mean(x),
                metrics.aggregate_median(x),
                metrics.aggregate_optimality_gap(x),
            ]
        )

    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
    points, intervals = rly.get_interval_estimates(scores, aggregate, reps=reps, confidence_interval_size=CONFIDENCE)
    table = {
        a: {
            name: [float(points[a][k]), float(intervals[a][0][k]), float(intervals[a][1][k])]
            for k, name in enumerate(("iqm", "mean", "median", "optimality_gap"))
        }
        for a in algos
    }
    return {"seeds": n, "tasks": envs, "normalised": {a: scores[a].tolist() for a in algos}, "metrics": table}, scores, []


def _aggregate_lines(aggregates: dict[str, Any], reps: int) -> list[str]:
    # the aggregates' sentence and table in the report
    seeds = f"{aggregates['seeds']} seed" + ("s" if aggregates["seeds"] != 1 else "")
    tasks = aggregates["tasks"]
    lines = [
        f"Normalised final evaluation returns (0: random actions, 1: the solved return, else SAC's published figure) "
        f"on {len(tasks)} tasks ({', '.join(tasks)}), {seeds} each; "
        f"{int(CONFIDENCE * 100)}% stratified-bootstrap intervals ({reps} replications, rliable).",
        "",
        "| algorithm | IQM | mean | median | optimality gap |",
        "|---|---|---|---|---|",
    ]
    for algo, values in aggregates["metrics"].items():
        cells = [f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]" for v in values.values()]
        lines.append(f"| {label(algo)} | " + " | ".join(cells) + " |")
    return lines


def suite_report(output: Path, reps: int = 2000, seed: int = 0) -> dict[str, Any]:
    """
    The suite's report from the finished runs in ``output`` (the folder of ``comparison --suite``).

    :param output: the suite's folder, one comparison folder per task
    :param reps: the bootstrap's replications for the aggregates' intervals
    :param seed: the bootstrap's seed (numpy's global generator is seeded with it, for rliable)
    :return: the summary written to ``summary.json``
    """
    all_runs: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for env in suite_tasks.SUITE:
        if any((output / env).glob("runs/seed_*/**/run.json")):
            runs = {a: r for a in ALGOS if (r := load_runs(output / env, env, a))}
            if runs:  # not when every run's files cannot be read (each named in a warning)
                all_runs[env] = runs
    envs = list(all_runs)
    if not envs:
        raise SystemExit(f"no finished run in {output}")
    lines = ["# The continuous-control suite: results", ""]
    summary: dict[str, Any] = {"tasks": {}}
    wall_runs: dict[str, tuple[dict[str, list[dict[str, Any]]], float]] = {}
    for env, runs in all_runs.items():
        table, figures = _task_table(env, runs)
        summary["tasks"][env] = figures
        lines += [f"## {env}", "", *table, ""]
        sb3, seconds = _wall_clock_runs(output, env)
        if sb3:
            wall_runs[env] = (sb3, seconds)
            table, figures = _wall_clock_table({a: r for a, r in runs.items() if a in ALGORITHMS}, sb3, seconds)
            summary.setdefault("wall_clock", {})[env] = figures
            lines += [
                f"At equal wall-clock time: SB3's algorithms with the Zoo's hyper-parameters ran {seconds:,.0f} s a run "
                "(the longest of our algorithms' median wall time at the budget); "
                "the last evaluation within that time, and the steps reached.",
                "",
                *table,
                "",
            ]
    # the aggregates of our algorithms with the recipe, at each task's budget
    finals = {
        algo: {
            env: summary["tasks"][env][algo]["evaluation"][suite_tasks.SUITE[env]]
            for env in envs
            if algo in summary["tasks"][env]
        }
        for algo in ALGOS
    }
    finals = {a: f for a, f in finals.items() if f}
    # the tasks every algorithm of ours with the recipe has finished; other rows join where they have them all
    ours = [a for a in finals if a in ALGORITHMS] or list(finals)
    complete = [env for env in envs if all(env in finals[a] for a in ours)]
    aggregates, scores, _ = _aggregates(finals, complete, reps, seed) if complete else ({}, None, [])
    summary["aggregates"] = aggregates
    if aggregates:
        lines += ["## Aggregates", "", *_aggregate_lines(aggregates, reps), ""]
        # and over the tasks where every algorithm of ours has more seeds than that, if there are two or more
        mine = {a: finals[a] for a in ours}
        seeds_of = {env: min(len(mine[a][env]) for a in ours) for env in complete}
        most = max(seeds_of.values())
        more_seeds = [env for env in complete if seeds_of[env] == most]
        if most > aggregates["seeds"] and len(more_seeds) >= 2:
            more, _, _ = _aggregates(mine, more_seeds, reps, seed)
            summary["aggregates_most_seeds"] = more
            lines += ["The same on the tasks with the most seeds:", "", *_aggregate_lines(more, reps), ""]
    (output / "benchmark.md").write_text("\n".join(lines))
    (output / "headline.md").write_text("\n".join(headline_table(summary)) + "\n")
    (output / "seeds.md").write_text("\n".join(seeds_table(summary)) + "\n")
    # each of our algorithms' rows, for its docs page
    (output / "algorithms").mkdir(exist_ok=True)
    for algo in ALGORITHMS:
        page = output / "algorithms" / f"{algo}.md"
        if any(algo in summary["tasks"][env] for env in envs):
            page.write_text("\n".join(_algorithm_table(algo, summary)) + "\n")
        else:
            page.unlink(missing_ok=True)
    (output / "summary.json").write_text(json.dumps(summary, indent=1, default=json_default) + "\n")
    _plot_curves(output / "curves.png", all_runs)
    _plot_wall_clock(output / "wall_clock.png", all_runs, wall_runs)
    if scores is not None:
        _plot_aggregates(output / "aggregates.png", scores, aggregates["metrics"], reps)
    return summary


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    return plt


def _style(algo: str) -> str:
    return "-" if algo in ALGORITHMS else ":" if algo in PAPER_VARIANTS else "--"


def _plot_curves(path: Path, all_runs: dict[str, dict[str, list[dict[str, Any]]]]) -> None:
    # evaluation return against steps, per task: the mean over seeds and its t interval
    plt = _pyplot()
    columns = 3
    rows = math.ceil(len(all_runs) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(5 * columns, 3.6 * rows), squeeze=False)
    for axis, (env, runs) in zip(axes.flat, all_runs.items(), strict=False):
        for algo, algo_runs in runs.items():
            length = min(len(r["eval_steps"]) for r in algo_runs)
            steps = algo_runs[0]["eval_steps"][:length]
            mean, half = t_interval(np.array([r["eval_returns"][:length] for r in algo_runs]))
            (line,) = axis.plot(steps, mean, _style(algo), label=f"{label(algo)} ({len(algo_runs)})")
            axis.fill_between(steps, mean - half, mean + half, color=line.get_color(), alpha=0.15)
        axis.set_title(env)
        axis.set_xlabel("environment steps")
        axis.set_ylabel("evaluation return")
        axis.legend(fontsize="x-small")
    for axis in list(axes.flat)[len(all_runs) :]:
        axis.set_visible(False)
    figure.suptitle(f"mean over seeds (their number in brackets), {int(CONFIDENCE * 100)}% t interval shaded")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _plot_wall_clock(
    path: Path,
    all_runs: dict[str, dict[str, list[dict[str, Any]]]],
    wall_runs: dict[str, tuple[dict[str, list[dict[str, Any]]], float]],
) -> None:
    # evaluation return against wall-clock seconds, each run a line: on the tasks where SB3's algorithms ran for
    # our wall time (up to it, marked), else on every task
    plt = _pyplot()
    envs = list(wall_runs) or list(all_runs)
    figure, axes = plt.subplots(1, len(envs), figsize=(5.5 * len(envs), 4), squeeze=False)
    for axis, env in zip(axes.flat, envs, strict=True):
        sb3, seconds = wall_runs.get(env, ({}, math.inf))
        runs = {a: r for a, r in all_runs[env].items() if a in ALGORITHMS or not sb3}
        for index, (algo, algo_runs) in enumerate({**runs, **sb3}.items()):
            for k, run in enumerate(algo_runs):
                shown = run["eval_wall_s"] <= seconds * 1.05
                legend = f"{label(algo)} ({len(algo_runs)})" if k == 0 else None
                axis.plot(run["eval_wall_s"][shown], run["eval_returns"][shown], _style(algo), color=f"C{index}",
                          label=legend, alpha=0.8)  # fmt: skip
        if sb3:
            axis.axvline(seconds, color="grey", linewidth=0.8)
        axis.set_title(env)
        axis.set_xlabel("wall-clock seconds (one process, one thread)")
        axis.set_ylabel("evaluation return")
        axis.legend(fontsize="x-small")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _plot_aggregates(path: Path, scores: dict[str, np.ndarray], metrics_table: dict[str, Any], reps: int) -> None:
    # the IQM with its interval, and rliable's performance profiles of the normalised scores
    from rliable import library as rly
    from rliable import plot_utils

    plt = _pyplot()
    labels = [label(a) for a in scores]
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [1, 1.6]})
    for k, algo in enumerate(scores):
        point, low, high = metrics_table[algo]["iqm"]
        left.errorbar([point], [k], xerr=[[point - low], [high - point]], fmt="o", color=f"C{k}", capsize=4)
    left.set_yticks(range(len(labels)), labels)
    left.set_xlabel("IQM of the normalised score")
    taus = np.linspace(-0.25, 1.5, 71)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        profiles, intervals = rly.create_performance_profile(scores, taus, reps=reps)
    colors = {algo: f"C{k}" for k, algo in enumerate(scores)}
    plot_utils.plot_performance_profiles(
        profiles, taus, performance_profile_cis=intervals, xlabel=r"normalised score $\tau$", ax=right, colors=colors
    )
    right.legend(right.get_lines()[: len(labels)], labels, fontsize="small")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
