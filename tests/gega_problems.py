"""Test problems for GEGA, importable by worker processes (spawned workers re-import them)."""

import os
import time

import numpy as np

from gega import FitnessByApproximation, Gene


def rosenbrock(genome: dict) -> float:
    x = np.array([genome[k] for k in sorted(genome)])
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def rastrigin(genome: dict) -> float:
    x = np.array([genome[k] for k in sorted(genome)])
    return float(10 * len(x) + np.sum(x**2 - 10 * np.cos(2 * np.pi * x)))


def box_genes(n: int, low: float, high: float, sigma: float | None = None) -> list[Gene]:
    mutation = "gaussian" if sigma else "linear"
    return [Gene(f"x{i}", low, high, mutation=mutation, sigma=sigma, mutation_probability=1.0 / n) for i in range(n)]


def noisy_run(genome: dict, seed: int) -> list[float]:
    """One "learning run": a noisy curve whose level depends on the genome and whose noise on the seed."""
    rng = np.random.default_rng(seed)
    level = rosenbrock(genome)
    return (level + rng.normal(0, 0.1, size=5)).tolist()


def mean_of_means(results: list) -> float:
    return float(np.mean([np.mean(r) for r in results]))


def noisy_fitness(repeats: int = 2) -> FitnessByApproximation:
    return FitnessByApproximation(noisy_run, mean_of_means, repeats=repeats)


def slow_run(genome: dict, seed: int) -> list[float]:
    time.sleep(0.05)
    return noisy_run(genome, seed)


def failing(genome: dict) -> float:
    if genome["x0"] > 0.5:
        raise RuntimeError("fitness failed on purpose")
    return rosenbrock(genome)


def dying(genome: dict) -> float:
    if genome["x0"] > 0.8:
        os._exit(3)  # the worker process dies
    return rosenbrock(genome)


def study(checkpoint=None, resume=False, workers=1, executor=None, seed=11, generations=30, batch=1, run=noisy_run):
    """The study the reproducibility and resume tests run, in this process or in a subprocess."""
    import gega

    ga = gega.GEGA(box_genes(3, -2.0, 2.0, sigma=0.4), population_size=6, generations=generations, batch=batch, seed=seed)
    fitness = FitnessByApproximation(run, mean_of_means, repeats=2)
    return gega.run(ga, fitness, workers=workers, executor=executor, checkpoint=checkpoint, resume=resume, verbose=0)


if __name__ == "__main__":
    import sys

    # python gega_problems.py CHECKPOINT: run (or resume) the slow study to its end
    study(sys.argv[1], resume=True, generations=40, run=slow_run)
