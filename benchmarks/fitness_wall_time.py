"""Wall time of one GEGA fitness evaluation of TOCLA (n learning runs of E episodes), with 1 and 2 workers.

Every measurement evaluates the same genome (the paper's Table III values) with the same seeds, through
``gega.run``'s own machinery: the n runs in this process one after the other (``workers=1``), then as
separate tasks of a 2-process pool (``workers=2``). ``--autograd`` adds the same evaluation with
``fast_updates=False`` (autograd and ``torch.optim.Adam``, the path before the compiled updates),
with 2 workers, in the same script.

    python benchmarks/fitness_wall_time.py --episodes 150 --repeats 2 --autograd
"""

from __future__ import annotations

import argparse
import json
import time

import gega
from sb3_tocla.tuning import SB3Fitness


def evaluate(fitness: SB3Fitness, workers: int) -> tuple[float, float, list[dict]]:
    genome = {"actor_learning_rate": 2.59986294e-3, "critic_learning_rate": 1.125209337e-3, "td_lambda": 0.5306405172}
    # a GA of population 1 would not be allowed: evaluate the runs as the driver does, one task each
    seeds = [gega.run_seed(0, 0, r) for r in range(fitness.repeats)]
    start = time.perf_counter()
    if workers == 1:
        results = [fitness.run(genome, s) for s in seeds]
    else:
        from gega.pool import _make_pool

        with _make_pool(workers) as pool:
            results = list(pool.map(fitness.run, [genome] * len(seeds), seeds))
    return time.perf_counter() - start, fitness.combine(results), results


def _steps(results: list[dict]) -> int:
    return sum(r["steps"] for r in results)


def _row(seconds: float, value: float, results: list[dict]) -> dict:
    steps = _steps(results)
    episodes = [len(r["returns"]) for r in results]
    return dict(seconds=seconds, fitness=value, episodes=episodes, steps=steps, steps_per_second=steps / seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--autograd", action="store_true", help="also time fast_updates=False with 2 workers")
    parser.add_argument("--output", default=None)
    args = parser.parse_args()
    fitness = SB3Fitness("TOCLA", "MountainCarContinuous-v0", episodes=args.episodes, repeats=args.repeats)
    rows = {}
    for workers in (1, 2):
        seconds, value, results = evaluate(fitness, workers)
        rows[str(workers)] = _row(seconds, value, results)
        print(f"{workers} worker(s): {seconds:7.1f} s, fitness {value:.1f}, {_steps(results)} steps", flush=True)
    print(f"speed-up with 2 workers: {rows['1']['seconds'] / rows['2']['seconds']:.2f}x")
    if args.autograd:
        autograd = SB3Fitness(
            "TOCLA",
            "MountainCarContinuous-v0",
            fixed_kwargs=dict(policy_kwargs=dict(fast_updates=False)),
            episodes=args.episodes,
            repeats=args.repeats,
        )
        seconds, value, results = evaluate(autograd, 2)
        rows["2 (autograd)"] = _row(seconds, value, results)
        print(f"2 workers, autograd: {seconds:7.1f} s, fitness {value:.1f}, {_steps(results)} steps", flush=True)
        # the two paths round differently, so their runs (and episode lengths) part ways: compare steps/s
        ratio = rows["2"]["steps_per_second"] / rows["2 (autograd)"]["steps_per_second"]
        print(f"compiled vs autograd, 2 workers, steps/s: {ratio:.2f}x")
    if args.output:
        with open(args.output, "w") as f:
            json.dump(dict(episodes=args.episodes, repeats=args.repeats, results=rows), f, indent=1)


if __name__ == "__main__":
    main()
