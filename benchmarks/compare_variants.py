"""Learning runs of several experiment folders side by side: the same algorithms and seeds under other settings.

For each folder and algorithm: the runs that solved (last 10 episodes average > 80), the mean return
per block of 10 episodes, the first episode where the mean over runs exceeds 80, and the per-run area
to the best return (Equ. 16 with one run), with the seeds where one folder beat another (paired: run
k has the same seed in every folder).

    python benchmarks/compare_variants.py results/paper-package results/paper-terminal results/paper-authors \
        --output benchmarks/results/variants.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sb3_tocla.experiments.layout import learn_run_path
from sb3_tocla.experiments.learn import read_learning_run
from sb3_tocla.experiments.paper import ALGORITHMS
from sb3_tocla.experiments.summary import solved_runs


def load(folder: Path, algo: str) -> np.ndarray | None:
    runs = []
    k = 0
    while learn_run_path(folder, algo, k).exists():
        runs.append(read_learning_run(learn_run_path(folder, algo, k))["returns"])
        k += 1
    return np.array(runs) if runs else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", type=Path)
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    rows = []
    for algo in ALGORITHMS:
        curves = {f: load(f, algo) for f in args.folders}
        curves = {f: c for f, c in curves.items() if c is not None}
        if not curves:
            continue
        for folder, returns in curves.items():
            mean = returns.mean(axis=0)
            above = np.flatnonzero(mean > 80)
            area = np.abs(100 - returns).sum(axis=1)
            blocks = returns[:, : returns.shape[1] // 10 * 10].reshape(len(returns), -1, 10).mean(axis=2).mean(axis=0)
            row = dict(
                algo=algo,
                folder=folder.name,
                runs=len(returns),
                solved=int(solved_runs(returns).sum()),
                first_episode_mean_above_80=int(above[0]) if above.size else None,
                area_median=float(np.median(area)),
                area_mean=float(area.mean()),
                block_means=blocks.round(1).tolist(),
            )
            rows.append(row)
            first = row["first_episode_mean_above_80"]
            print(
                f"{algo:6s} {folder.name:22s} solved {row['solved']:2d}/{row['runs']:2d}  mean > 80 from episode "
                f"{first if first is not None else '-':>4}  area median {row['area_median']:7.0f}  "
                f"blocks {' '.join(f'{b:.0f}' for b in blocks[:6])}"
            )
        names = list(curves)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                n = min(len(curves[a]), len(curves[b]))
                area_a = np.abs(100 - curves[a][:n]).sum(axis=1)
                area_b = np.abs(100 - curves[b][:n]).sum(axis=1)
                wins = int((area_a < area_b).sum())
                print(f"{algo:6s}   {a.name} beats {b.name} on {wins} of {n} paired seeds (lower area)")
                rows.append(dict(algo=algo, paired=[a.name, b.name], seeds=n, first_wins=wins))
    if args.output:
        args.output.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
