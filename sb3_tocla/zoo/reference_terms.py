"""
StreamAC read on stream AC(lambda)'s own terms: the mean return of the training episodes in the last
50,000-step bin (its reference's metric, from our runs' Monitor files) beside our deterministic
evaluation, mean and 95% t interval over seeds, next to the reference's figures.

    python -m sb3_tocla.zoo.reference_terms results/reference-terms --at 2000000
    python -m sb3_tocla.zoo.reference_terms results/benchmark --envs Hopper-v5 Walker2d-v5 --at 2000000 3000000

Each folder holds one comparison folder per task (``<folder>/<env>/``, as ``comparison --suite``
and :data:`~sb3_tocla.zoo.suite.REFERENCE_TERMS`'s runs make them); the table is written to
``<folder>/reference_terms.md`` and printed.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sb3_tocla.zoo.curves import REFERENCE_BIN, eval_at, last_bin_return
from sb3_tocla.zoo.layout import load_runs, write_atomic
from sb3_tocla.zoo.suite import STREAM_AC_REFERENCE
from sb3_tocla.zoo.suite_report import t_interval

__all__ = ["main", "reference_table"]


def _reference(env: str) -> float | None:
    # the reference's figure of this task (its v4 version's, for our v5 tasks)
    for ours, (figure, version) in STREAM_AC_REFERENCE.items():
        if env in (ours, version):
            return figure
    return None


def _cell(values: Sequence[float]) -> str:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return "-"
    mean, half = t_interval(np.asarray(finite))
    return f"{float(mean):,.0f} ± {float(half):,.0f} ({len(finite)})"


def reference_table(
    folder: Path, envs: Sequence[str] | None, at: Sequence[int], algos: Sequence[str] = ("stream_ac",)
) -> list[str]:
    """
    The table's lines: per task, algorithm and step count, the last bin's mean training return and
    the deterministic evaluation there, each as mean ± 95% t half-width (seeds), each seed's training
    return, and the reference's figure.

    :param folder: the folder of the tasks' comparison folders
    :param envs: the tasks (None: every task folder in ``folder``)
    :param at: the step counts to read the runs at (multiples of 50,000)
    :param algos: the Zoo names of the algorithms
    """
    tasks = list(envs) if envs else sorted(p.name for p in folder.iterdir() if (p / "comparison.json").exists())
    lines = [
        f"| task | algorithm | steps | training return, last {REFERENCE_BIN:,}-step bin | deterministic evaluation "
        "| seeds: their training return | reference |",
        "|---|---|---|---|---|---|---|",
    ]
    for env in tasks:
        for algo in algos:
            runs = load_runs(folder / env, env, algo)
            for steps in at:
                done = [run for run in runs if run["curve"].steps[-1] >= steps - REFERENCE_BIN and run["steps"] >= steps]
                if not done:
                    continue
                training = [last_bin_return(run["curve"], steps) for run in done]
                evaluation = [eval_at(run["eval_steps"], run["eval_returns"], steps) for run in done]
                figure = _reference(env)
                by_seed = ", ".join(f"{run['seed']}: {value:,.0f}" for run, value in zip(done, training, strict=True))
                lines.append(
                    f"| {env} | {algo} | {steps:,} | {_cell(training)} | {_cell(evaluation)} | {by_seed} | "
                    f"{'-' if figure is None else f'{figure:,.0f}'} |"
                )
    return lines


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path, help="the folder of the tasks' comparison folders")
    parser.add_argument("--envs", nargs="+", default=None, help="these tasks only (default: every task folder)")
    parser.add_argument("--at", nargs="+", type=int, default=[2_000_000], help="step counts, multiples of 50,000")
    parser.add_argument("--algos", nargs="+", default=["stream_ac"], help="the Zoo names of the algorithms")
    args = parser.parse_args(argv)
    if not args.folder.is_dir():
        raise SystemExit(f"{args.folder} is not a folder of comparison folders")
    lines = reference_table(args.folder, args.envs, args.at, args.algos)
    if len(lines) == 2:
        raise SystemExit(f"no finished run in {args.folder} reaches {args.at} steps")
    write_atomic(args.folder / "reference_terms.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
