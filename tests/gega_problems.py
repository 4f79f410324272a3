"""Test problems for GEGA, importable by worker processes (spawned workers re-import them)."""

import os
import threading
import time

import numpy as np

from gega import FitnessByApproximation, Gene, Pruned, PruningError, run_seed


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


# what a hanging run waits for: set by nobody in a worker process (the driver kills it), by the test
# in this process (for an executor of threads, whose runs cannot be killed)
RELEASE = threading.Event()
HANG_SECONDS = 600.0


def hanging(genome: dict) -> float:
    """Where dying dies, this hangs."""
    if genome["x0"] > 0.8:
        RELEASE.wait(HANG_SECONDS)
    return rosenbrock(genome)


def dozing(genome: dict) -> float:
    """Where dying dies, this sleeps for 8 s: a hang that ends (for a Dask worker, which is not killed)."""
    if genome["x0"] > 0.8:
        time.sleep(8.0)
    return rosenbrock(genome)


def refusing(genome: dict) -> float:
    """Where dying dies, this raises: the failures a study of dying or hanging must record, and nothing else."""
    if genome["x0"] > 0.8:
        raise RuntimeError("refused on purpose")
    return rosenbrock(genome)


# A prunable fitness shaped like Equ. 16 with B = 0: each "learning run" has CURVE_EPISODES episodes
# whose returns (<= 0) approach 0 at a rate set by the genome, plus seeded noise. The returns are
# multiples of 1/64 and small, so every sum below is exact in floating point.
CURVE_EPISODES = 30
CURVE_REPEATS = 2


def curve_returns(genome: dict, seed: int) -> list[float]:
    rng = np.random.default_rng(seed)
    level = rosenbrock(genome)
    costs = level * 0.85 ** np.arange(CURVE_EPISODES) + np.abs(rng.normal(0.0, 1.0, CURVE_EPISODES))
    return (-np.round(costs * 64) / 64).tolist()


def curve_run(genome: dict, seed: int, stop_at: float | None = None, returns=curve_returns):
    """One run; given stop_at, it stops once its own partial sum proves the fitness >= stop_at."""
    curve = returns(genome, seed)
    for e in range(1, CURVE_EPISODES + 1):
        if stop_at is not None and max(curve[:e]) > 0.0:
            raise PruningError(f"a return above B = 0: {max(curve[:e])}")
        if stop_at is not None and e < CURVE_EPISODES and -sum(curve[:e]) / CURVE_REPEATS >= stop_at:
            return Pruned(curve[:e])
    return curve


def sharing_curve_run(genome: dict, seed: int, stop_at: float | None = None, peers=None, pause: float = 0.002):
    """
    curve_run whose runs share their bounds: after each episode (``pause`` seconds, so that parallel
    runs overlap) it publishes its returns so far and stops once they, with its peers', prove the
    fitness >= stop_at.
    """
    curve = curve_returns(genome, seed)
    for e in range(1, CURVE_EPISODES + 1):
        time.sleep(pause)
        if stop_at is not None and max(curve[:e]) > 0.0:
            raise PruningError(f"a return above B = 0: {max(curve[:e])}")
        if peers is not None:
            peers.publish(curve[:e])
        theirs = [r for other in ([] if peers is None else peers.others()) for r in other]
        if stop_at is not None and e < CURVE_EPISODES and -sum(curve[:e] + theirs) / CURVE_REPEATS >= stop_at:
            return Pruned(curve[:e])
    return curve


def sharing_curve_study(
    prune=True, share_bounds=True, workers=1, checkpoint=None, resume=False, seed=3, generations=40, batch=1, **kwargs
):
    """curve_study with runs that share their bounds."""
    import gega

    ga = gega.GEGA(curve_genes(), population_size=6, generations=generations, tournament_size=4, batch=batch, seed=seed)
    fitness = FitnessByApproximation(
        sharing_curve_run, curve_fitness, repeats=CURVE_REPEATS, prunable=True, shares_bounds=True
    )
    return gega.run(
        ga, fitness, workers=workers, checkpoint=checkpoint, resume=resume, prune=prune, share_bounds=share_bounds,
        verbose=0, **kwargs,
    )  # fmt: skip


def curve_fitness(results: list) -> float:
    """Equ. 16 with B = 0; with runs cut short, the bound (1/n) sum_i sum_{e <= k_i} (B - R_ie)."""
    if any(isinstance(r, Pruned) for r in results):
        return -sum(sum(r.result if isinstance(r, Pruned) else r) for r in results) / CURVE_REPEATS
    return float(np.abs(np.mean(results, axis=0)).sum())


def overshooting_returns(genome: dict, seed: int) -> list[float]:
    """Like curve_returns, but good genomes return more than B = 0 in their last episode."""
    curve = curve_returns(genome, seed)
    if rosenbrock(genome) < 2.0:
        curve[-1] = 0.5
    return curve


def overshooting_run(genome: dict, seed: int, stop_at: float | None = None):
    return curve_run(genome, seed, stop_at, returns=overshooting_returns)


def curve_genes(tolerance: float = 0.0) -> list[Gene]:
    return [
        Gene(f"x{i}", -2.0, 2.0, mutation="gaussian", sigma=0.4, mutation_probability=1 / 3, tolerance=tolerance)
        for i in range(3)
    ]


def curve_study(
    prune=True, workers=1, checkpoint=None, resume=False, run=curve_run, tolerance=0.0, seed=3, generations=40, batch=1, tour=4
):
    """A GA study on the prunable curve fitness; a coarse ``tolerance`` makes the memory reuse pruned genomes."""
    import gega

    ga = gega.GEGA(
        curve_genes(tolerance), population_size=6, generations=generations, tournament_size=tour, batch=batch, seed=seed
    )
    fitness = FitnessByApproximation(run, curve_fitness, repeats=CURVE_REPEATS, prunable=True)
    return gega.run(ga, fitness, workers=workers, checkpoint=checkpoint, resume=resume, prune=prune, verbose=0)


def study(checkpoint=None, resume=False, workers=1, executor=None, seed=11, generations=30, batch=1, run=noisy_run):
    """The study the reproducibility and resume tests run, in this process or in a subprocess."""
    import gega

    ga = gega.GEGA(box_genes(3, -2.0, 2.0, sigma=0.4), population_size=6, generations=generations, batch=batch, seed=seed)
    fitness = FitnessByApproximation(run, mean_of_means, repeats=2)
    return gega.run(ga, fitness, workers=workers, executor=executor, checkpoint=checkpoint, resume=resume, verbose=0)


def children_hang_run(genome: dict, seed: int) -> list[float]:
    """noisy_run, but the runs of the children of study() hang (those of its initial population do not)."""
    if seed not in {run_seed(11, i, r) for i in range(6) for r in range(2)}:
        time.sleep(HANG_SECONDS)
    return noisy_run(genome, seed)


def interrupted_study(checkpoint: str, workers: int | str) -> None:
    """study() with hanging children, to interrupt: in ``workers`` processes, or ``"inline"`` in this one."""
    if workers == "inline":  # a local function: not picklable, so it runs in this process
        study(checkpoint, resume=True, generations=10, run=lambda genome, seed: children_hang_run(genome, seed))
    else:
        study(checkpoint, resume=True, workers=int(workers), generations=10, run=children_hang_run)


if __name__ == "__main__":
    import sys

    # python gega_problems.py CHECKPOINT: run (or resume) the slow study to its end
    study(sys.argv[1], resume=True, generations=40, run=slow_run)
