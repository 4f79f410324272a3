"""The return of uniformly random actions on each task of the suite: the zero of the benchmark's normalised scores.

    python benchmarks/random_scores.py --episodes 100 --output benchmarks/results/random_scores.json

Each task is made with ``gymnasium.make``, seeded once (seed 0), and played with actions drawn
uniformly from its action space (seeded too); the mean and standard deviation of the episode
returns are written as JSON. ``sb3_tocla.zoo.suite.RANDOM_SCORES`` holds the means.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

from sb3_tocla.zoo.suite import SUITE


def random_returns(env_id: str, episodes: int, seed: int = 0) -> list[float]:
    env = gym.make(env_id)
    env.action_space.seed(seed)
    returns = []
    env.reset(seed=seed)
    for _ in range(episodes):
        env.reset()
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return returns


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--output", type=Path, default=Path(__file__).parent / "results" / "random_scores.json")
    args = parser.parse_args()
    scores = {}
    for env_id in SUITE:
        returns = random_returns(env_id, args.episodes)
        scores[env_id] = dict(mean=float(np.mean(returns)), std=float(np.std(returns)), episodes=len(returns))
        print(f"{env_id:>28}: {scores[env_id]['mean']:10.1f} +- {scores[env_id]['std']:.1f}", flush=True)
    args.output.write_text(json.dumps(scores, indent=1) + "\n")


if __name__ == "__main__":
    main()
