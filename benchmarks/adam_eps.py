"""Which Adam epsilon reproduces the paper's learning curves: 1e-8 (torch's default) or 0.01?

Trains each algorithm with the paper's Table III values on MountainCarContinuous-v0 for a number of
episodes, with both epsilons and the same seeds, and prints the mean return per block of 10 episodes.
Writes the figures to a JSON file.

    python benchmarks/adam_eps.py --algos TOCLA CACLA --seeds 0 1 2 --episodes 50 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def one_run(algo: str, eps: float, seed: int, episodes: int) -> list[float]:
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

    import sb3_tocla

    # time limits bootstrapped, as when benchmarks/results/adam_eps.json was made (the default then)
    model = getattr(sb3_tocla, algo)(
        "MlpPolicy",
        "MountainCarContinuous-v0",
        seed=seed,
        bootstrap_time_limits=True,
        policy_kwargs=dict(optimizer_kwargs=dict(eps=eps, fused=True)),
    )
    model.learn(10**9, callback=StopTrainingOnMaxEpisodes(episodes))
    return [float(r) for r in model.get_env().envs[0].get_episode_rewards()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["TOCLA", "CACLA"])
    parser.add_argument("--eps", nargs="+", type=float, default=[1e-8, 0.01])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--output", default="adam_eps.json")
    args = parser.parse_args()

    jobs = [(a, e, s) for a in args.algos for e in args.eps for s in args.seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {job: pool.submit(one_run, *job, args.episodes) for job in jobs}
        results = {job: f.result() for job, f in futures.items()}
    rows = []
    for algo in args.algos:
        for eps in args.eps:
            curves = np.array([results[(algo, eps, s)] for s in args.seeds])
            blocks = curves.reshape(len(args.seeds), -1, 10).mean(axis=2)
            rows.append(
                dict(
                    algo=algo,
                    eps=eps,
                    seeds=args.seeds,
                    block_means=blocks.mean(axis=0).round(1).tolist(),
                    per_seed=blocks.round(1).tolist(),
                    final_10=float(curves[:, -10:].mean()),
                    # a run "reaches the goal" in an episode with return > 0 (failing ones score about -50)
                    first_goal=[int(np.argmax(c > 0)) + 1 if (c > 0).any() else None for c in curves],
                    solved_fraction=float(np.mean(curves[:, -10:].mean(axis=1) > 80)),
                )
            )
            row = rows[-1]
            print(
                f"{algo:6s} eps={eps:<6g} mean return per 10 episodes {row['block_means']}, last 10 > 80 in "
                f"{row['solved_fraction']:.0%} of runs, first goal episode per seed {row['first_goal']}"
            )
    with open(args.output, "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
