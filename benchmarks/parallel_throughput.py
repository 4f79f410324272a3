"""Throughput of learning runs with 1 and 2 worker processes (the unit of GEGA's parallel work).

Each task trains a fresh TOCLA (defaults, 400-300 networks) on MountainCarContinuous-v0 for a fixed
number of steps; the same tasks run one after the other in this process, then on GEGA's own pool of
2 spawned processes (one torch thread each). Prints the wall times and the ratio.

    python benchmarks/parallel_throughput.py --tasks 8 --steps 3000
"""

from __future__ import annotations

import argparse
import json
import time


def learning_run(steps: int, seed: int) -> int:
    import torch

    torch.set_num_threads(1)
    from sb3_tocla import TOCLA

    model = TOCLA("MlpPolicy", "MountainCarContinuous-v0", seed=seed)
    model.learn(steps)
    return model.num_timesteps


def warm_up(seconds: float) -> None:
    """Import what a learning run imports, and hold the worker so the other one takes the next call."""
    import sb3_tocla  # noqa: F401

    time.sleep(seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", type=int, default=8)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--output", default=None)
    args = parser.parse_args()
    from gega.pool import _make_pool

    seeds = list(range(args.tasks))
    start = time.perf_counter()
    total = sum(learning_run(args.steps, s) for s in seeds)
    one = time.perf_counter() - start
    with _make_pool(2) as pool:
        list(pool.map(warm_up, [1.0, 1.0]))  # both workers up with torch imported: time the work only
        start = time.perf_counter()
        assert sum(pool.map(learning_run, [args.steps] * args.tasks, seeds)) == total
        two = time.perf_counter() - start
    print(f"1 worker: {one:.1f} s ({total / one:.0f} steps/s); 2 workers: {two:.1f} s ({total / two:.0f} steps/s)")
    print(f"throughput ratio: {one / two:.2f}x")
    if args.output:
        with open(args.output, "w") as f:
            json.dump(dict(tasks=args.tasks, steps=args.steps, one_worker_s=one, two_workers_s=two, ratio=one / two), f)


if __name__ == "__main__":
    main()
