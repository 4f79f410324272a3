"""Hyper-parameter tuning with GEGA: an SB3 model's learning curve as a genome's fitness (the paper, section V-A)."""

from sb3_tocla.tuning.episodes import EpisodeRun, episode_budget, train_for_episodes
from sb3_tocla.tuning.fitness import area_lower_bound, area_to_best
from sb3_tocla.tuning.sb3_fitness import SB3Fitness
from sb3_tocla.tuning.search_spaces import paper_genes

__all__ = [
    "EpisodeRun",
    "SB3Fitness",
    "area_lower_bound",
    "area_to_best",
    "episode_budget",
    "paper_genes",
    "train_for_episodes",
]
