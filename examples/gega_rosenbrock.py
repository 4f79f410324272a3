"""GEGA on the 4-D Rosenbrock function, on 2 processes, with a checkpoint that a second call resumes."""

from pathlib import Path

import numpy as np

import gega


def rosenbrock(genome: dict[str, float]) -> float:
    x = np.array([genome[f"x{i}"] for i in range(4)])
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def make_ga() -> gega.GEGA:
    genes = [gega.Gene(f"x{i}", -2.0, 2.0, mutation="gaussian", sigma=0.3, mutation_probability=0.25) for i in range(4)]
    return gega.GEGA(genes, population_size=8, generations=400, seed=0)


if __name__ == "__main__":
    checkpoint = Path("gega_rosenbrock.jsonl")
    result = gega.run(make_ga(), rosenbrock, workers=2, checkpoint=checkpoint, resume=checkpoint.exists())
    print(f"best {result.best_fitness:.4g} at {result.best_genome} after {result.n_evaluated} evaluations")
    print("generation 0, 100, 200, 400 best:", [round(result.generations[g]["best"], 4) for g in (0, 100, 200, 400)])
