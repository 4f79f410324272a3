"""The report of an experiment: Tables III-V as Markdown and Fig. 3-9 as PNG, from the folder's data alone."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

import gega
from sb3_tocla.experiments.layout import learn_run_path, optimise_run_dir
from sb3_tocla.experiments.learn import read_learning_run
from sb3_tocla.experiments.paper import ALGORITHMS, TABLE_III, TABLE_IV, TABLE_IV_GENERATIONS, TABLE_V, TABLE_V_EPISODES
from sb3_tocla.experiments.presets import scale_text
from sb3_tocla.experiments.summary import (
    best_fitness_by_generation,
    mean_std,
    solved_runs,
    table_iv_rows,
    table_v_rows,
)

__all__ = ["load_learning", "load_optimisation", "make_report"]

_GENES = (("actor_learning_rate", "α_π"), ("critic_learning_rate", "α_c"), ("td_lambda", "λ"))  # noqa: RUF001


def load_optimisation(output: Path, runs: int) -> tuple[dict[str, list[gega.Result]], list[str]]:
    """
    The optimisation runs in ``output``, finished or not.

    :param output: the experiment's folder
    :param runs: the optimisation runs per algorithm of its preset
    :return: per algorithm its runs' results (incomplete ones included), and what is missing or unfinished
    """
    results: dict[str, list[gega.Result]] = {}
    missing = []
    for algo in ALGORITHMS:
        if not any((optimise_run_dir(output, algo, run) / "checkpoint.jsonl").exists() for run in range(runs)):
            missing.append(f"{algo}: no optimisation run (0 of {runs})")
            continue
        for run in range(runs):
            checkpoint = optimise_run_dir(output, algo, run) / "checkpoint.jsonl"
            if not checkpoint.exists():
                missing.append(f"{algo} optimisation run {run}: not started")
                continue
            result = gega.load_result(checkpoint)
            if result.stop_reason == "incomplete":
                reached = len(result.generations) - 1
                total = result.settings["generations"]
                missing.append(f"{algo} optimisation run {run}: unfinished (generation {max(reached, 0)} of {total})")
            if result.generations:
                results.setdefault(algo, []).append(result)
    return results, missing


def load_learning(output: Path, runs: int) -> tuple[dict[str, np.ndarray], list[str]]:
    """
    The learning runs in ``output``.

    :param output: the experiment's folder
    :param runs: the learning runs per algorithm of its preset
    :return: per algorithm the returns of its finished runs, shape (runs found, episodes), and what is missing
    """
    returns: dict[str, np.ndarray] = {}
    missing = []
    for algo in ALGORITHMS:
        found = []
        if not (output / "learn" / algo).is_dir():
            missing.append(f"{algo}: no learning run (0 of {runs})")
            continue
        for run in range(runs):
            path = learn_run_path(output, algo, run)
            if path.exists():
                found.append(read_learning_run(path)["returns"])
            else:
                failed = path.with_name(path.stem + ".error.txt")
                reason = f"failed ({failed.read_text().strip()})" if failed.exists() else "not run"
                missing.append(f"{algo} learning run {run}: {reason}")
        if found:
            returns[algo] = np.array(found)
    return returns, missing


def _cell(values: list[float] | np.ndarray, digits: int = 0) -> str:
    if len(values) == 0:
        return "-"
    mean, std = mean_std(values)
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _sig(value: float) -> str:
    return f"{value:.4g}"


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _table_iii(results: dict[str, list[gega.Result]]) -> tuple[str, str]:
    rows, compared = [], []
    for algo in ALGORITHMS:
        finished = [r for r in results.get(algo, []) if r.stop_reason != "incomplete"]
        row, row_compared = [f"{algo} ({len(finished)} runs)"], [algo]
        for gene, _ in _GENES:
            values = [r.best_genome[gene] for r in finished if gene in r.best_genome]
            cell = f"{_sig(mean_std(values)[0])} ± {_sig(mean_std(values)[1])}" if values else ""
            paper = TABLE_III[algo].get(gene)
            row.append(cell)
            row_compared += [cell, f"{_sig(paper[0])} ± {_sig(paper[1])}" if paper else ""]
        rows.append(row)
        compared.append(row_compared)
    names = [label for _, label in _GENES]
    table = _markdown(["Algorithm", *names], rows)
    comparison = _markdown(["Algorithm", *(f"{n} {who}" for n in names for who in ("(ours)", "(paper)"))], compared)
    return table, comparison


def _fitness_curves(results: dict[str, list[gega.Result]], generations: int) -> dict[str, list[np.ndarray]]:
    # per algorithm, per run: the best fitness after each generation the run reached
    return {
        algo: [best_fitness_by_generation(r.generations, len(r.generations) - 1)[: generations + 1] for r in runs]
        for algo, runs in results.items()
    }


def _table_iv(curves: dict[str, list[np.ndarray]], generations: int) -> tuple[str, str | None]:
    rows = []
    for g in table_iv_rows(generations):
        rows.append([str(g), *(_cell([c[g] for c in curves.get(a, []) if len(c) > g]) for a in ALGORITHMS)])
    rows.append(["lowest", *(_cell([]) if a not in curves else f"{min(c.min() for c in curves[a]):.0f}" for a in ALGORITHMS)])
    table = _markdown(["Generation", *ALGORITHMS], rows)
    if generations != 400:
        return table, None
    compared = []
    for i, paper_g in enumerate(TABLE_IV_GENERATIONS):
        g = table_iv_rows(generations)[i]
        cells = []
        for a in ALGORITHMS:
            mean, std = TABLE_IV[a][i]
            cells += [_cell([c[g] for c in curves.get(a, []) if len(c) > g]), f"{mean:.0f} ± {std:.0f}"]
        compared.append([f"{g} (paper: {paper_g})", *cells])
    header = ["Generation", *(f"{a} {who}" for a in ALGORITHMS for who in ("(ours)", "(paper)"))]
    return table, _markdown(header, compared)


def _table_v(returns: dict[str, np.ndarray], episodes: int) -> tuple[str, str]:
    rows, compared = [], []
    for e in table_v_rows(episodes):
        rows.append([str(e), *(_cell(returns[a][:, e]) if a in returns else "-" for a in ALGORITHMS)])
        if e in TABLE_V_EPISODES:
            i = TABLE_V_EPISODES.index(e)
            cells = []
            for a in ALGORITHMS:
                mean, std = TABLE_V[a][i]
                cells += [_cell(returns[a][:, e]) if a in returns else "-", f"{mean:.0f} ± {std:.0f}"]
            compared.append([str(e), *cells])
    header = ["Episode", *(f"{a} {who}" for a in ALGORITHMS for who in ("(ours)", "(paper)"))]
    return _markdown(["Episode", *ALGORITHMS], rows), _markdown(header, compared)


# ---- figures ------------------------------------------------------------------------------------


def _pyplot():
    try:
        import matplotlib
    except ImportError as error:
        raise ImportError("the report's figures need matplotlib: pip install 'sb3-tocla[extra]'") from error
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _violin_box(plt, data: dict[str, list[float]], ylabel: str, title: str, log: bool, path: Path) -> None:
    names = [a for a in ALGORITHMS if data.get(a)]
    values = [np.log10(data[a]) if log else np.asarray(data[a]) for a in names]
    fig, ax = plt.subplots(figsize=(6, 4))
    spread = [v for v in values if len(v) > 1 and np.ptp(v) > 0]
    if spread:
        positions = [i + 1 for i, v in enumerate(values) if len(v) > 1 and np.ptp(v) > 0]
        ax.violinplot(spread, positions=positions, showextrema=False)
    ax.boxplot(values, tick_labels=names, showmeans=True, widths=0.2)
    ax.set_ylabel(f"log10 {ylabel}" if log else ylabel)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _save(plt, fig, ax, xlabel: str, ylabel: str, short_title: str, path: Path) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend()
    ax.set_title(short_title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _mean_band(ax, x: np.ndarray, curves: np.ndarray, label: str) -> None:
    mean, std = curves.mean(axis=0), curves.std(axis=0)
    ax.plot(x, mean, label=label)
    ax.fill_between(x, mean - std, mean + std, alpha=0.2)


def make_report(output: Path, solved_return: float = 80.0) -> dict[str, Any]:
    """
    Write ``output/report``: ``report.md`` (all tables and figures, with the scale they came from),
    ``table_iii.md``, ``table_iv.md``, ``table_v.md``, their ``*_vs_paper.md`` comparisons, and
    ``fig3_actor_learning_rate.png`` ... ``fig9_ac_solved_failed.png``. What the data does not
    allow (a missing run, an unfinished study) is left out and listed.

    :param output: the experiment's folder
    :param solved_return: Fig. 9: a run solved the task if its last 10 episodes average above this
    :return: ``files`` (written) and ``missing`` (one line per run or item not there)
    """
    identity = json.loads((output / "experiment.json").read_text())
    preset = identity["preset"]
    folder = output / "report"
    folder.mkdir(parents=True, exist_ok=True)
    results, missing = load_optimisation(output, preset["optimisation_runs"])
    returns, missing_learning = load_learning(output, preset["learning_runs"])
    missing += missing_learning
    files: list[Path] = []
    sections = [
        f"# Report: preset `{preset['name']}`, variant `{identity['variant']}`\n",
        f"Scale: {scale_text(preset)}. Environment: {preset['env_id']}. "
        f"Extra constructor arguments: {identity['kwargs'] or 'none'}. Seed of run 0: {identity['seed']}.\n",
    ]

    def write(name: str, text: str, title: str) -> None:
        (folder / name).write_text(text)
        files.append(folder / name)
        sections.append(f"## {title}\n\n{text}")

    plt = _pyplot()

    def figure(name: str, title: str) -> Path:
        files.append(folder / name)
        sections.append(f"## {title}\n\n![{title}]({name})\n")
        return folder / name

    if results:
        table, comparison = _table_iii(results)
        write("table_iii.md", table, "Table III: the best genomes, mean ± std over optimisation runs")
        write("table_iii_vs_paper.md", comparison, "Table III next to the paper's")
        curves = _fitness_curves(results, preset["generations"])
        table, comparison = _table_iv(curves, preset["generations"])
        write("table_iv.md", table, "Table IV: the best fitness by generation, mean ± std over optimisation runs")
        if comparison is not None:
            write("table_iv_vs_paper.md", comparison, "Table IV next to the paper's")

        finished = {a: [r for r in rs if r.stop_reason != "incomplete"] for a, rs in results.items()}
        for number, (gene, label) in zip((3, 4, 5), _GENES, strict=True):
            data = {a: [r.best_genome[gene] for r in rs if gene in r.best_genome] for a, rs in finished.items()}
            if any(data.values()):
                name = f"fig{number}_{gene.replace('td_', '')}.png"
                log = gene.endswith("learning_rate")
                title = f"Fig. {number}: the selected {label} over optimisation runs"
                _violin_box(plt, data, label, title, log, figure(name, title))

        fig, ax = plt.subplots(figsize=(7, 4))
        for algo in ALGORITHMS:
            runs = [c for c in curves.get(algo, []) if len(c) == preset["generations"] + 1]
            if runs:
                array = np.array(runs)
                x = np.arange(array.shape[1])
                ax.errorbar(
                    x,
                    array.mean(axis=0),
                    yerr=array.std(axis=0),
                    label=f"{algo} ({len(runs)} runs)",
                    errorevery=max(1, len(x) // 20),
                    capsize=2,
                )
        ax.set_yscale("log")
        title = "Fig. 6: the best fitness by generation, mean ± std over optimisation runs"
        _save(plt, fig, ax, "generation", "best fitness (Equ. 16)", "Fig. 6", figure("fig6_fitness_by_generation.png", title))

        data = {a: [r.best_fitness for r in rs] for a, rs in finished.items() if rs}
        if data:
            title = "Fig. 7: the best fitness of each optimisation run"
            _violin_box(plt, data, "best fitness", title, False, figure("fig7_best_fitness.png", title))

    if returns:
        table, comparison = _table_v(returns, preset["learning_episodes"])
        write("table_v.md", table, "Table V: the return by episode, mean ± std over learning runs")
        write("table_v_vs_paper.md", comparison, "Table V next to the paper's")

        fig, ax = plt.subplots(figsize=(7, 4))
        for algo in ALGORITHMS:
            if algo in returns:
                _mean_band(ax, np.arange(returns[algo].shape[1]), returns[algo], f"{algo} ({len(returns[algo])} runs)")
        title = "Fig. 8: the return by episode, mean ± std over learning runs"
        _save(plt, fig, ax, "episode", "return", "Fig. 8", figure("fig8_return_per_episode.png", title))

        if "AC" in returns:
            solved = solved_runs(returns["AC"], solved_return)
            fig, ax = plt.subplots(figsize=(7, 4))
            x = np.arange(returns["AC"].shape[1])
            for mask, label in ((solved, "solved"), (~solved, "failed")):
                if mask.any():
                    _mean_band(ax, x, returns["AC"][mask], f"AC, {label} ({int(mask.sum())} runs)")
            title = (
                f"Fig. 9: AC's learning runs, solved (last 10 episodes average > {solved_return:g}) and failed, "
                f"mean ± std: {int(solved.sum())} of {len(solved)} solved"
            )
            _save(plt, fig, ax, "episode", "return", "Fig. 9", figure("fig9_ac_solved_failed.png", title))

        rows = []
        for algo in ALGORITHMS:
            if algo in returns:
                solved = solved_runs(returns[algo], solved_return)
                rows.append([algo, f"{int(solved.sum())} of {len(solved)}", f"{returns[algo][:, -10:].mean():.1f}"])
        write(
            "solved.md",
            _markdown(
                ["Algorithm", f"runs solved (last 10 episodes > {solved_return:g})", "mean return, last 10 episodes"], rows
            ),
            "Runs that solved the task",
        )

    if not results:
        missing.append("no optimisation run: Tables III and IV, Fig. 3-7 left out")
    if not returns:
        missing.append("no learning run: Table V, Fig. 8 and 9 left out")
    if missing:
        sections.append("## Missing\n\n" + "\n".join(f"- {m}" for m in missing) + "\n")
    (folder / "report.md").write_text("\n".join(sections))
    files.append(folder / "report.md")
    return dict(files=[str(f) for f in files], missing=missing)
