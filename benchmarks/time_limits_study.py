"""Time limits bootstrapped or terminal, with and without the time feature: the suite's runs side by side.

Reads four suite folders of ``python -m sb3_tocla.zoo.comparison --suite`` (the same algorithms and
seeds, each with one setting changed by ``--hyperparams``) and prints, per task and algorithm, the
evaluation return at the task's budget and the mean of the evaluations in the last quarter of the
budget (less noisy than one evaluation), and the share of the training episodes within the budget
that the time limit cut (where none is cut, the variants of the time limit's treatment are the same
run), then per variant the mean normalised score over the tasks and the tasks where the variant is
above the baseline (the first folder). Only the seeds present in
every folder count (paired: seed s has the same initial networks everywhere). Writes the figures to
a JSON file.

    python benchmarks/time_limits_study.py --algos tocla stream_ac \\
        --folders results/benchmark results/benchmark-bootstrap results/benchmark-no-time-feature \\
        results/benchmark-bootstrap-no-time-feature \\
        --names "terminal" "bootstrapped" "terminal, no time feature" "bootstrapped, no time feature" \\
        --output benchmarks/results/time_limits_study.json

The folders were made with (``--no-long-runs``: every run ends at its task's budget; the baseline's
long runs on Hopper-v5 and Walker2d-v5 are the same runs up to the budget, the recipe's step sizes
being constant):

    python -m sb3_tocla.zoo.comparison --suite --no-long-runs --algos tocla stream_ac --seeds 1 \\
        --output results/benchmark-bootstrap --hyperparams bootstrap_time_limits:True
    ... --output results/benchmark-no-time-feature --hyperparams env_wrapper:None
    ... --output results/benchmark-bootstrap-no-time-feature --hyperparams bootstrap_time_limits:True env_wrapper:None
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

from sb3_tocla.zoo import suite as suite_tasks
from sb3_tocla.zoo.curves import eval_at
from sb3_tocla.zoo.layout import load_runs
from sb3_tocla.zoo.suite_report import normalised

#: the share of the budget, at its end, whose evaluations are averaged
LAST_SHARE = 0.25


def cut_share(episode_ends: np.ndarray, budget: int, time_limit: int) -> float:
    """
    The share of the training episodes ended within ``budget`` steps that lasted ``time_limit`` steps,
    the episodes the time limit cut (an episode that terminates at its last allowed step counts too:
    the Monitor file does not tell the two apart).

    :param episode_ends: the step count at the end of each episode, increasing (the Monitor's lengths, summed)
    :param budget: the steps
    :param time_limit: the task's ``max_episode_steps``
    """
    ends = np.asarray(episode_ends)
    lengths = np.diff(ends[ends <= budget], prepend=0)
    return float(np.mean(lengths >= time_limit)) if lengths.size else math.nan


def scores(folder: Path, env: str, algo: str) -> dict[int, tuple[float, float, float]]:
    """
    Each finished seed's evaluation at the task's budget, its mean evaluation in the budget's last
    quarter and the share of its training episodes that the time limit cut.

    :param folder: a suite folder (its task folders inside)
    :param env: the task
    :param algo: the Zoo name of the algorithm
    :return: ``{seed: (final, last quarter, cut share)}``
    """
    budget = suite_tasks.SUITE[env]
    time_limit = gym.spec(env).max_episode_steps
    result = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runs = load_runs(folder / env, env, algo) if (folder / env).exists() else []
    for run in runs:
        steps, returns = np.asarray(run["eval_steps"]), np.asarray(run["eval_returns"])
        last = returns[(steps > (1 - LAST_SHARE) * budget) & (steps <= budget)]
        result[run["seed"]] = (
            eval_at(steps, returns, budget),
            float(last.mean()) if last.size else math.nan,
            cut_share(run["monitor_steps"], budget, time_limit),
        )
    return result


def _number(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:,.0f}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--folders", type=Path, nargs="+", required=True, help="suite folders; the first is the baseline")
    parser.add_argument("--names", nargs="+", required=True, help="one name per folder")
    parser.add_argument("--algos", nargs="+", default=["tocla", "stream_ac"], help="Zoo names of the algorithms")
    parser.add_argument("--output", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args(argv)
    if len(args.names) != len(args.folders):
        parser.error(f"argument --names: one per folder ({len(args.folders)}), got {len(args.names)}")

    figures: dict = {"names": args.names, "folders": [str(f) for f in args.folders], "tasks": {}}
    normalised_scores = {algo: {name: [] for name in args.names} for algo in args.algos}
    above = {algo: {name: [] for name in args.names[1:]} for algo in args.algos}
    print("| task | algorithm | " + " | ".join(args.names) + " | episodes cut |")
    print("|---|---|" + "---|" * (len(args.names) + 1))
    for env in suite_tasks.SUITE:
        for algo in args.algos:
            per_folder = [scores(folder, env, algo) for folder in args.folders]
            seeds = sorted(set.intersection(*(set(s) for s in per_folder)))
            if not seeds:
                continue
            # the final evaluation, the last quarter's mean and the share cut, each a mean over the seeds, folder by folder
            final, last, cut = ([float(np.mean([s[seed][k] for seed in seeds])) for s in per_folder] for k in range(3))
            figures["tasks"].setdefault(env, {})[algo] = {
                "seeds": seeds,
                "final": final,
                "last_quarter": last,
                "episodes_cut": cut,
            }
            for name, value in zip(args.names, last, strict=True):
                normalised_scores[algo][name].append(normalised(value, env))
            for name, value in zip(args.names[1:], last[1:], strict=True):
                if value > last[0]:
                    above[algo][name].append(env)
            cells = [f"{_number(f)} ({_number(q)})" for f, q in zip(final, last, strict=True)]
            cuts = " / ".join(f"{c:.0%}" for c in cut)
            print(f"| {env} | {algo} | " + " | ".join(cells) + f" | {cuts} |")
    print("\ncells: the evaluation at the budget (the mean evaluation in the budget's last quarter), mean over seeds;")
    print("episodes cut: the share of the training episodes that the time limit cut, folder by folder")
    figures["mean_normalised_last_quarter"] = {
        algo: {name: float(np.mean(v)) if v else math.nan for name, v in by_name.items()}
        for algo, by_name in normalised_scores.items()
    }
    figures["tasks_above_baseline"] = above
    for algo in args.algos:
        tasks = len(normalised_scores[algo][args.names[0]])
        means = ", ".join(f"{name} {value:.2f}" for name, value in figures["mean_normalised_last_quarter"][algo].items())
        print(f"{algo} ({tasks} tasks): mean normalised score of the last quarter: {means}")
        for name, envs in above[algo].items():
            print(f"  {name} above {args.names[0]} on {len(envs)} of {tasks}: {', '.join(envs) or '-'}")
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(figures, indent=1) + "\n")


if __name__ == "__main__":
    main()
