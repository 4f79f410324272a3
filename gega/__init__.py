"""GEGA: the steady-state genetic algorithm of the TOCLA paper, seeded, parallel and resumable.

numpy only: no torch, no Stable-Baselines3.
"""

from gega.checkpoint import CheckpointMismatchError, CheckpointWarning
from gega.core import GEGA, Candidate
from gega.driver import Result, load_result, run
from gega.fitness import FitnessByApproximation, Pruned, PruningError, run_seed
from gega.genes import Gene

__all__ = [
    "GEGA",
    "Candidate",
    "CheckpointMismatchError",
    "CheckpointWarning",
    "FitnessByApproximation",
    "Gene",
    "Pruned",
    "PruningError",
    "Result",
    "load_result",
    "run",
    "run_seed",
]
