"""Tune TOCLA's learning rates and lambda with GEGA on MountainCarContinuous-v0 (a small study).

The paper's study is population 8, 400 generations, 2 runs of 150 episodes per genome: weeks of CPU.
This one is sized to show the pieces working in a few minutes on 2 cores; change the numbers
for a real study, or use the command line: ``python -m sb3_tocla.tuning --help``.
"""

import gega
from sb3_tocla.tuning import SB3Fitness, paper_genes

if __name__ == "__main__":
    fitness = SB3Fitness("TOCLA", "MountainCarContinuous-v0", episodes=10, repeats=2)
    ga = gega.GEGA(paper_genes("TOCLA"), population_size=4, generations=8, seed=0)
    result = gega.run(ga, fitness.as_fitness(), workers=2, checkpoint="tune_tocla.jsonl", resume=True)
    print("best genome:", result.best_genome, "fitness:", result.best_fitness)
    for generation in result.generations:
        print(f"generation {generation['generation']:3d}: best {generation['best']:8.1f}  mean {generation['mean']:8.1f}")
