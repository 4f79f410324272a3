"""
The report of one comparison: from the finished runs in a comparison's folder
(:mod:`sb3_tocla.zoo.layout`), ``comparison.md`` (the table of training and evaluation returns at
each budget, the seeds solved, the wall time), ``comparison.png`` (the training curves) and
``summary.json`` (every number behind them). The suite's report is :mod:`sb3_tocla.zoo.suite_report`.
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
from sb3_tocla.zoo.curves import WINDOW, eval_at, return_at, solve_step, training_curve
from sb3_tocla.zoo.layout import ALGOS, PAPER_VARIANTS, json_default, label, load_run, read_settings

__all__ = ["report"]


def _mean_std(values: Sequence[float]) -> str:
    values = np.asarray(values, dtype=float)
    values = values[~np.isnan(values)]
    if values.size == 0:
        return "-"
    return f"{values.mean():.1f} ± {values.std():.1f}"


def report(output: Path, budgets: Sequence[int] | None = None, solved_return: float | None = None) -> dict[str, Any]:
    """
    The comparison's table, plot and summary, from the finished runs in ``output``. A run with a
    file that cannot be read is left out, with a warning that names the file; a ``comparison.json``
    that cannot be read is rebuilt from the settings the runs record.

    :param output: the comparison's folder
    :param budgets: the step budgets of the table's columns (default: 20,000 and the runs' steps)
    :param solved_return: the return that counts as solved (default: the environment's
        ``reward_threshold``; NaN: none, the table's solved columns are left empty)
    :return: the summary written to ``summary.json``
    :raises SystemExit: when ``output`` holds no comparison or no finished run that can be read
    """
    import gymnasium as gym

    settings = read_settings(output)
    if settings is None:
        raise SystemExit(f"no comparison in {output}: run it first (without --report-only)")
    env, steps = settings["env"], int(settings["steps"])
    budgets = sorted({min(int(b), steps) for b in (budgets or (20_000, steps))})
    if solved_return is None:
        solved_return = gym.spec(env).reward_threshold
        if solved_return is None:
            raise SystemExit(f"{env} has no reward_threshold: give --solved-return")
    seed_folders = sorted((output / "runs").glob("seed_*"), key=lambda path: int(path.name.split("_")[1]))
    seeds = [int(path.name.split("_")[1]) for path in seed_folders]
    grid = np.linspace(steps / 50, steps, 50).astype(int)

    rows, summary = [], {"settings": settings, "budgets": budgets, "solved_return": solved_return, "algorithms": {}}
    curves: dict[str, np.ndarray] = {}
    for algo in ALGOS:
        runs = [run for seed in seeds if (run := load_run(output, seed, algo, env)) is not None]
        if not runs:
            continue
        solve = [None if math.isnan(solved_return) else solve_step(run["curve"], solved_return) for run in runs]
        solved = [s for s in solve if s is not None]
        wall = np.array([run["wall_time_s"] for run in runs])
        entry = {
            "seeds": len(runs),
            "training_return": {b: [return_at(run["curve"], b) for run in runs] for b in budgets},
            "eval_return": {b: [eval_at(run["eval_steps"], run["eval_returns"], b) for run in runs] for b in budgets},
            "episodes": {b: [int(np.searchsorted(run["curve"].steps, b, side="right")) for run in runs] for b in budgets},
            "solve_steps": solve,
            "wall_time_s": wall.tolist(),
        }
        summary["algorithms"][algo] = entry
        curves[algo] = np.array([training_curve(run["curve"], grid) for run in runs])
        cells = [label(algo), str(len(runs))]
        for b in budgets:
            cells += [_mean_std(entry["training_return"][b]), _mean_std(entry["eval_return"][b])]
        cells += [
            f"{np.median(entry['episodes'][budgets[-1]]):.0f}",
            "-" if math.isnan(solved_return) else f"{len(solved)} / {len(runs)}",
            f"{np.median(solved):,.0f}" if solved else "-",
            f"{np.median(wall):,.0f}",
        ]
        rows.append(cells)
    if not rows:
        raise SystemExit(f"no finished run in {output}")

    header = ["algorithm", "seeds"]
    for b in budgets:
        header += [f"training return at {b:,}", f"evaluation return at {b:,}"]
    header += [
        f"episodes in {budgets[-1]:,} steps (median)",
        f"solved (last {WINDOW} ≥ {solved_return:g})",
        "steps to solve (median)",
        "wall time per run (s, median)",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    (output / "comparison.md").write_text("\n".join(lines) + "\n")
    (output / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default) + "\n")
    _plot(output / "comparison.png", grid, curves, env, solved_return)
    return summary


def _plot(path: Path, grid: np.ndarray, curves: dict[str, np.ndarray], env: str, solved_return: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, axis = plt.subplots(figsize=(8, 5))
    for algo, runs in curves.items():
        with warnings.catch_warnings():  # NaN before a run's first episode ends
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(runs, axis=0)
            low, high = np.nanpercentile(runs, 25, axis=0), np.nanpercentile(runs, 75, axis=0)
        style = "-" if algo in ALGORITHMS else ":" if algo in PAPER_VARIANTS else "--"
        (line,) = axis.plot(grid, mean, style, label=f"{label(algo)} ({len(runs)} seed{'s' if len(runs) != 1 else ''})")
        axis.fill_between(grid, low, high, color=line.get_color(), alpha=0.15)
    if not math.isnan(solved_return):
        axis.axhline(solved_return, color="grey", linewidth=0.8, linestyle=":")
    axis.set_xlabel("environment steps")
    axis.set_ylabel(f"training return (mean of the last {WINDOW} episodes)")
    axis.set_title(f"{env}: mean over seeds, interquartile range shaded")
    axis.legend(loc="lower right", fontsize="small")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
