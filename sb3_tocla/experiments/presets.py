"""The scales an experiment runs at: the paper's, and smaller ones for a laptop and for the tests."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from sb3_tocla import registry

__all__ = ["PRESETS", "VARIANTS", "Preset", "get_preset", "scale_text", "variant_kwargs"]


@dataclass(frozen=True)
class Preset:
    """
    The size of both experiments (the paper, section V).

    :param name: the preset's name
    :param description: what it is for, and what was scaled
    :param optimisation_runs: GEGA studies per algorithm, each with its own seed
    :param generations: T_max, the children bred by each study
    :param population: P, the GA's population size
    :param tournament: the tournament size
    :param repeats: n, the learning runs that score one genome
    :param optimisation_episodes: E, the episodes of each of those runs
    :param learning_runs: M, the learning runs per algorithm of the performance experiment
    :param learning_episodes: the episodes of each of those runs
    :param env_id: the gymnasium environment
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    """

    name: str
    description: str
    optimisation_runs: int
    generations: int
    population: int
    tournament: int
    repeats: int
    optimisation_episodes: int
    learning_runs: int
    learning_episodes: int
    env_id: str = "MountainCarContinuous-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The preset as a JSON-serialisable dict."""
        return asdict(self)


PRESETS: dict[str, Preset] = {
    preset.name: preset
    for preset in (
        Preset(
            "paper",
            "the paper's scale: 10 optimisation runs x 400 generations (population 8, tournament 4, 2 runs of 150 episodes "
            "per genome), then 20 learning runs x 150 episodes",
            optimisation_runs=10,
            generations=400,
            population=8,
            tournament=4,
            repeats=2,
            optimisation_episodes=150,
            learning_runs=20,
            learning_episodes=150,
        ),
        Preset(
            "quick",
            "the paper's shape in about 30 minutes on 2 cores: 2 optimisation runs x 12 generations (population 8, "
            "tournament 4, 2 runs of 15 episodes per genome), then 5 learning runs x 40 episodes",
            optimisation_runs=2,
            generations=12,
            population=8,
            tournament=4,
            repeats=2,
            optimisation_episodes=15,
            learning_runs=5,
            learning_episodes=40,
        ),
        Preset(
            "smoke",
            "a check that everything runs, in a couple of minutes: 1 optimisation run x 2 generations (population 3, "
            "tournament 2, 1 run of 2 episodes per genome), then 2 learning runs x 3 episodes, episodes cut at 200 steps",
            optimisation_runs=1,
            generations=2,
            population=3,
            tournament=2,
            repeats=1,
            optimisation_episodes=2,
            learning_runs=2,
            learning_episodes=3,
            env_kwargs={"max_episode_steps": 200},
        ),
    )
}

#: the algorithms' variants: the package's defaults, or the choices of the paper's authors' code
#: (:attr:`sb3_tocla.registry.AlgorithmSpec.authors_variant`), per algorithm
VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "package": {name: {} for name in registry.ALGORITHMS},
    "authors": {name: dict(spec.authors_variant) for name, spec in registry.ALGORITHMS.items()},
}


def scale_text(preset: dict[str, Any]) -> str:
    """
    The scale of an experiment in words, from a preset's numbers.

    :param preset: :meth:`Preset.to_dict`, with or without its description
    :return: e.g. "10 optimisation runs x 400 generations (population 8, tournament 4, 2 runs x 150 episodes per
        genome); 20 learning runs x 150 episodes"
    """
    p = preset
    limit = p["env_kwargs"].get("max_episode_steps")
    return (
        f"{p['optimisation_runs']} optimisation runs x {p['generations']} generations (population {p['population']}, "
        f"tournament {p['tournament']}, {p['repeats']} runs x {p['optimisation_episodes']} episodes per genome); "
        f"{p['learning_runs']} learning runs x {p['learning_episodes']} episodes"
        + (f"; episodes cut at {limit} steps" if limit else "")
    )


def get_preset(name: str) -> Preset:
    """
    A preset by name.

    :param name: ``"paper"``, ``"quick"`` or ``"smoke"``
    :return: the preset
    """
    if name not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
    return PRESETS[name]


def variant_kwargs(variant: str, algo: str) -> dict[str, Any]:
    """
    The constructor arguments of an algorithm's variant.

    :param variant: ``"package"`` (the package's defaults) or ``"authors"`` (the paper's authors' code)
    :param algo: one of :data:`sb3_tocla.registry.ALGORITHMS`
    :return: the arguments (a new dict)
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {sorted(VARIANTS)}, got {variant!r}")
    if algo not in VARIANTS[variant]:
        raise ValueError(f"algo must be one of {sorted(VARIANTS[variant])}, got {algo!r}")
    return dict(VARIANTS[variant][algo])
