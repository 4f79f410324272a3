"""The paper's authors' choices, one at a time: online vs episode-end replay actor, time limits bootstrapped vs terminal.

Trains each algorithm with the paper's Table III values on MountainCarContinuous-v0 for a number of
episodes in every variant, with the same seeds (so the same initial networks in every variant), and
prints the mean return per block of 10 episodes and the runs whose last 10 episodes average > 80.
Writes the figures to a JSON file.

    python benchmarks/ablations.py --algos TOCLA CACLA --seeds 0 1 2 3 4 --episodes 50 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

VARIANTS: dict[str, dict] = {
    "online actor, time limits bootstrapped": dict(bootstrap_time_limits=True),
    "online actor, time limits terminal": dict(bootstrap_time_limits=False),
    "replay actor, time limits bootstrapped": dict(actor_update="episode_replay", bootstrap_time_limits=True),
    "replay actor, time limits terminal": dict(actor_update="episode_replay", bootstrap_time_limits=False),
}


def one_run(algo: str, variant: str, seed: int, episodes: int) -> list[float]:
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

    import sb3_tocla

    model = getattr(sb3_tocla, algo)("MlpPolicy", "MountainCarContinuous-v0", seed=seed, **VARIANTS[variant])
    model.learn(10**9, callback=StopTrainingOnMaxEpisodes(episodes))
    return [float(r) for r in model.get_env().envs[0].get_episode_rewards()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["TOCLA", "CACLA"])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--output", default="ablations.json")
    args = parser.parse_args()
    if args.episodes % 10:
        parser.error("--episodes must be a multiple of 10 (blocks of 10 episodes)")

    jobs = [(a, v, s) for a in args.algos for v in args.variants for s in args.seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {job: pool.submit(one_run, *job, args.episodes) for job in jobs}
        results = {job: f.result() for job, f in futures.items()}
    rows = []
    for algo in args.algos:
        for variant in args.variants:
            curves = np.array([results[(algo, variant, s)] for s in args.seeds])
            blocks = curves.reshape(len(args.seeds), -1, 10).mean(axis=2)
            solved = int((blocks[:, -1] > 80).sum())
            rows.append(
                dict(
                    algo=algo,
                    variant=variant,
                    kwargs=VARIANTS[variant],
                    seeds=args.seeds,
                    block_means=blocks.mean(axis=0).round(1).tolist(),
                    per_seed=blocks.round(1).tolist(),
                    solved=solved,
                    returns=curves.round(3).tolist(),
                )
            )
            block_text = " / ".join(f"{b:.1f}" for b in blocks.mean(axis=0))
            print(f"{algo:6s} {variant:40s} {block_text}   last-10 mean > 80: {solved} of {len(args.seeds)}")
    with open(args.output, "w") as f:
        json.dump(dict(episodes=args.episodes, results=rows), f, indent=1)


if __name__ == "__main__":
    main()
