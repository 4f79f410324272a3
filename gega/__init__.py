"""GEGA: the steady-state genetic algorithm of the TOCLA paper, seeded, parallel and resumable.

numpy only: no torch, no Stable-Baselines3.
"""

from gega.checkpoint import CheckpointMismatchError, CheckpointWarning
from gega.core import GEGA, Candidate
from gega.driver import run
from gega.fitness import FitnessByApproximation, Pruned, PruningError, run_seed
from gega.genes import Gene
from gega.peers import Peers
from gega.results import Result, load_result

__all__ = [
    "GEGA",
    "Candidate",
    "CheckpointMismatchError",
    "CheckpointWarning",
    "FitnessByApproximation",
    "Gene",
    "Peers",
    "Pruned",
    "PruningError",
    "Result",
    "load_result",
    "run",
    "run_seed",
]
