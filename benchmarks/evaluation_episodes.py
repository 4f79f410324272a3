"""How the suite's evaluation episodes end: a fall, or the time limit.

Reads a suite folder of ``python -m sb3_tocla.zoo.comparison --suite`` and prints, per task,
algorithm and seed, the evaluation (10 deterministic episodes) at the task's budget (and, for the
long runs of Hopper-v5 and Walker2d-v5, at their end): its mean return,
its mean episode length and how many of its episodes ran to the time limit, with the best evaluation
of the run and where it was, and the mean of the evaluations in the last quarter of the budget (less
noisy than one). A policy that stands still on BipedalWalker-v3 scores near 0 in episodes that all
run to the limit; one that falls scores about -100 in short ones: the return alone does not tell
the two apart. Writes the figures to a JSON file.

    python benchmarks/evaluation_episodes.py --folder results/benchmark \\
        --output benchmarks/results/evaluation_episodes.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

from sb3_tocla.zoo import ALGORITHMS, layout
from sb3_tocla.zoo import suite as suite_tasks


def run_figures(evaluations: dict[str, np.ndarray], budget: int, time_limit: int) -> dict[str, float]:
    """
    The figures of one run's evaluations at a budget.

    :param evaluations: the Zoo's ``evaluations.npz``: ``timesteps``, ``results`` and ``ep_lengths``
        (evaluations x episodes)
    :param budget: the steps at which the run is read (its last evaluation within them)
    :param time_limit: the task's ``max_episode_steps``
    :return: the figures, by name
    """
    steps = np.asarray(evaluations["timesteps"])
    returns = np.asarray(evaluations["results"], dtype=float)
    lengths = np.asarray(evaluations["ep_lengths"])
    within = np.flatnonzero(steps <= budget)
    if within.size == 0:
        raise ValueError(f"no evaluation within the budget of {budget:,} steps")
    last = within[-1]
    means = returns[within].mean(axis=1)
    best = int(np.argmax(means))
    last_quarter = within[steps[within] > 0.75 * budget]
    return {
        "steps": int(steps[last]),
        "return": float(means[-1]),
        "length": float(lengths[last].mean()),
        "to_the_limit": int((lengths[last] >= time_limit).sum()),
        "episodes": int(lengths.shape[1]),
        "best": float(means[best]),
        "best_at": int(steps[within][best]),
        "last_quarter_mean": float(returns[last_quarter].mean()) if last_quarter.size else float("nan"),
    }


def suite_figures(folder: Path, algos: list[str]) -> dict[str, dict[str, dict[str, dict[str, dict[str, float]]]]]:
    """
    :param folder: the suite's folder
    :param algos: the algorithms (Zoo names)
    :return: figures by task, algorithm, seed ("seed_0", ...) and steps read at (the budget, and the
        long runs' end where a run went past the budget); runs not finished are left out
    """
    figures: dict[str, dict[str, dict[str, dict[str, dict[str, float]]]]] = {}
    for env in suite_tasks.SUITE:
        time_limit = gym.spec(env).max_episode_steps
        for algo in algos:
            for seed_folder in sorted((folder / env).glob("runs/seed_*"), key=lambda p: int(p.name.split("_")[1])):
                seed = int(seed_folder.name.split("_")[1])
                run_folder = layout.run_folder(folder / env, seed, algo)
                npz = layout.zoo_log(run_folder, env) / "evaluations.npz"
                if not (run_folder / "run.json").exists() or not npz.exists():
                    continue
                with np.load(npz) as evaluations:
                    evaluations = dict(evaluations)
                budgets = [suite_tasks.SUITE[env]]
                if evaluations["timesteps"][-1] > budgets[0]:
                    budgets.append(suite_tasks.run_steps(env))
                rows = {str(b): run_figures(evaluations, b, time_limit) for b in budgets}
                figures.setdefault(env, {}).setdefault(algo, {})[seed_folder.name] = rows
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--folder", type=Path, default=Path("results/benchmark"), help="the suite's folder")
    parser.add_argument("--algos", nargs="+", default=list(ALGORITHMS), help="the algorithms' Zoo names")
    parser.add_argument("--output", type=Path, default=None, help="the JSON file of the figures")
    args = parser.parse_args()
    figures = suite_figures(args.folder, args.algos)
    for env, by_algo in figures.items():
        print(f"{env} (budget {suite_tasks.SUITE[env]:,}, time limit {gym.spec(env).max_episode_steps:,})")
        for algo, by_seed in by_algo.items():
            for seed, rows in by_seed.items():
                for budget, f in rows.items():
                    print(
                        f"  {algo:10s} {seed} at {int(budget):>9,}: return {f['return']:9,.0f}, length {f['length']:7,.0f}, "
                        f"{f['to_the_limit']}/{f['episodes']} to the limit; best {f['best']:9,.0f} at {f['best_at']:,}; "
                        f"last quarter {f['last_quarter_mean']:9,.0f}"
                    )
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(figures, indent=1) + "\n")


if __name__ == "__main__":
    main()
