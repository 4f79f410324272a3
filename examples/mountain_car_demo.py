"""The four algorithms on MountainCarContinuous-v0 with the paper's hyper-parameters, side by side.

Trains AC, CACLA, FAC and TOCLA (Table III learning rates and lambda, Adam eps 0.01) for a number of
episodes and seeds, in parallel processes, prints the mean return per block of 10 episodes for each
algorithm and saves a learning-curve plot and the raw returns.

    python examples/mountain_car_demo.py                           # a few minutes
    python examples/mountain_car_demo.py --episodes 150 --seeds 20  # the paper's scale (hours)
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ALGOS = ("AC", "CACLA", "FAC", "TOCLA")


def learning_run(algo: str, seed: int, episodes: int) -> tuple[list[float], float]:
    """Train one model for ``episodes`` episodes; return its episode returns and wall time."""
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

    import sb3_tocla

    start = time.perf_counter()
    model = getattr(sb3_tocla, algo)("MlpPolicy", "MountainCarContinuous-v0", seed=seed)
    model.learn(total_timesteps=episodes * 999, callback=StopTrainingOnMaxEpisodes(episodes))
    returns = [float(r) for r in model.get_env().envs[0].get_episode_rewards()]
    return returns, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=30, help="episodes per learning run (paper: 150)")
    parser.add_argument("--seeds", type=int, default=2, help="learning runs per algorithm (paper: 20)")
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--output", type=Path, default=Path("demo_output"))
    args = parser.parse_args()
    args.output.mkdir(parents=True, exist_ok=True)

    jobs = [(algo, seed) for algo in args.algos for seed in range(args.seeds)]
    print(f"{len(jobs)} learning runs of {args.episodes} episodes on {args.workers} processes...", flush=True)
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {job: pool.submit(learning_run, *job, args.episodes) for job in jobs}
        results = {job: future.result() for job, future in futures.items()}

    block = min(10, args.episodes)
    n_blocks = args.episodes // block
    header = " ".join(f"{f'ep {b * block + 1}-{(b + 1) * block}':>10s}" for b in range(n_blocks))
    print(f"\nMean return per block of {block} episodes, over {args.seeds} seed(s):")
    print(f"{'algorithm':10s} {header} {'last 10':>9s} {'minutes':>8s}")
    curves = {}
    for algo in args.algos:
        returns = np.array([results[(algo, seed)][0] for seed in range(args.seeds)])
        minutes = sum(results[(algo, seed)][1] for seed in range(args.seeds)) / 60
        curves[algo] = returns
        blocks = returns[:, : n_blocks * block].reshape(args.seeds, n_blocks, block).mean(axis=(0, 2))
        cells = " ".join(f"{b:10.1f}" for b in blocks)
        print(f"{algo:10s} {cells} {returns[:, -10:].mean():9.1f} {minutes:8.1f}")

    (args.output / "returns.json").write_text(json.dumps({a: c.tolist() for a, c in curves.items()}))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    episodes = np.arange(1, args.episodes + 1)
    for algo, returns in curves.items():
        mean = returns.mean(axis=0)
        ax.plot(episodes, mean, label=algo)
        if args.seeds > 1:
            sem = returns.std(axis=0, ddof=1) / np.sqrt(args.seeds)
            ax.fill_between(episodes, mean - sem, mean + sem, alpha=0.2)
    ax.set(xlabel="episode", ylabel="return", title=f"MountainCarContinuous-v0, {args.seeds} seed(s) per algorithm")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.output / "learning_curves.png", dpi=120)
    print(f"\nSaved {args.output / 'learning_curves.png'} and {args.output / 'returns.json'}")


if __name__ == "__main__":
    main()
