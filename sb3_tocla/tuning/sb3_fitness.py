"""A GEGA fitness that builds a Stable-Baselines3 model from a genome, trains it and scores its learning curve."""

from __future__ import annotations

import functools
import importlib
import math
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

import gega
from sb3_tocla import registry
from sb3_tocla.tuning.episodes import check_run, train_for_episodes
from sb3_tocla.tuning.fitness import area_lower_bound, area_to_best

__all__ = ["ALGORITHMS", "RESERVED_KWARGS", "SB3_ALGORITHMS", "SB3Fitness"]

#: the algorithms of Stable-Baselines3 itself that a fitness takes by name
SB3_ALGORITHMS = ("PPO", "A2C", "SAC", "TD3", "DDPG")

#: the algorithms known by name, and the module each is imported from when a run needs it
ALGORITHMS: dict[str, str] = {
    **dict.fromkeys(registry.ALGORITHMS, "sb3_tocla"),
    **dict.fromkeys(SB3_ALGORITHMS, "stable_baselines3"),
}

#: the constructor arguments :meth:`SB3Fitness.run` sets itself: neither the fixed arguments nor the genome may give them
RESERVED_KWARGS = ("policy", "env", "seed", "verbose")


def _algorithm_name(algo: str) -> str:
    name = algo.upper()
    if name not in ALGORITHMS:
        raise ValueError(f"algo must be an SB3 algorithm class or one of {sorted(ALGORITHMS)}, got {algo!r}")
    return name


class SB3Fitness:
    """
    The fitness of a hyper-parameter genome as the paper computes it (Equ. 16, "fitness by
    approximation"): ``repeats`` learning runs of ``episodes`` episodes each, every run a fresh model
    and env with its own seed, scored by :func:`~sb3_tocla.tuning.area_to_best` of their returns.

    It is prunable (docs/gega.md, "Pruning"): given ``stop_at``, a run ends as soon as its
    episodes, with those its peers (the genome's other runs) have run so far, prove the genome's
    fitness is at least ``stop_at`` (:func:`~sb3_tocla.tuning.area_lower_bound`), which is exact as
    long as no episode's return exceeds ``best``. A run that sees one raises
    :class:`gega.PruningError`, and :func:`gega.run` goes on without pruning.

    The genome's values are constructor arguments of the algorithm (e.g. ``actor_learning_rate``).
    The object holds only names, numbers and dicts, so it pickles to the worker processes of
    :func:`gega.run`; its bound methods :meth:`run` and :meth:`combine` are the ``run`` and
    ``combine`` of :meth:`as_fitness`.

    :param algo: an SB3 algorithm class (``sb3_tocla.TOCLA``, ``stable_baselines3.PPO``, ...) or the
        name of one of :data:`ALGORITHMS`: ours (:data:`sb3_tocla.registry.ALGORITHMS`) or
        :data:`SB3_ALGORITHMS` (imported when a run needs it)
    :param env_id: the gymnasium id of the environment, made anew for every run
    :param fixed_kwargs: constructor arguments shared by every genome (e.g. ``policy_kwargs``);
        ``device`` defaults to ``"cpu"``, since parallel runs of small networks are faster there
    :param episodes: E, the episodes of each learning run, >= 1
    :param repeats: n, the learning runs per genome, >= 1
    :param best: B, the best possible return of an episode: an upper bound of every episode's return
        (100 on MountainCarContinuous-v0), which pruning relies on
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    """

    def __init__(
        self,
        algo: type[BaseAlgorithm] | str,
        env_id: str,
        fixed_kwargs: dict[str, Any] | None = None,
        episodes: int = 150,
        repeats: int = 2,
        best: float = 100.0,
        env_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if isinstance(algo, str):
            algo = _algorithm_name(algo)
        elif not (isinstance(algo, type) and issubclass(algo, BaseAlgorithm)):
            raise ValueError(f"algo must be an SB3 algorithm class or one of {sorted(ALGORITHMS)}, got {algo!r}")
        if not isinstance(env_id, str) or not env_id:
            raise ValueError(f"env_id must be a gymnasium environment id, got {env_id!r}")
        fixed_kwargs = dict(fixed_kwargs or {})
        reserved = sorted(set(fixed_kwargs) & set(RESERVED_KWARGS))
        if reserved:
            raise ValueError(f"fixed_kwargs must not set {reserved}: SB3Fitness.run sets them itself")
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
        if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
            raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
        if not isinstance(best, (int, float)) or not math.isfinite(best):
            raise ValueError(f"best must be a finite number, got {best!r}")
        self.algo = algo
        self.env_id = env_id
        self.fixed_kwargs = fixed_kwargs
        self.episodes = episodes
        self.repeats = repeats
        self.best = float(best)
        self.env_kwargs = dict(env_kwargs or {})

    @property
    def algorithm_class(self) -> type[BaseAlgorithm]:
        """The algorithm class, imported on first use when ``algo`` was given by name."""
        if isinstance(self.algo, str):
            return getattr(importlib.import_module(ALGORITHMS[self.algo]), self.algo)
        return self.algo

    def run(
        self, genome: dict[str, float], seed: int, stop_at: float | None = None, peers: gega.Peers | None = None
    ) -> dict[str, Any] | gega.Pruned:
        """
        One learning run (:func:`~sb3_tocla.tuning.episodes.train_for_episodes`, as the experiments'
        learning runs): a fresh env and model, trained for exactly ``episodes`` episodes, or fewer
        when ``stop_at`` is given and the episodes so far (this run's, and its peers') prove the
        genome's fitness is >= ``stop_at``.

        :param genome: constructor arguments of the algorithm, gene name -> value
        :param seed: the seed of the model and the env
        :param stop_at: end the run once its episodes prove the fitness is >= this (None: never);
            the episodes it runs are the same as without it
        :param peers: the genome's other runs (with ``stop_at``; None: this run bounds on its own),
            to which the run publishes its returns at the end of every episode
        :return: ``{"returns": [...], "steps": n}``, the return of each episode in order and the
            environment steps it learned from; wrapped in :class:`gega.Pruned` (with fewer than
            ``episodes`` returns) when it stopped early
        :raises gega.PruningError: with ``stop_at``, when an episode's return exceeds ``best``
        """
        stop_early = None if stop_at is None else functools.partial(self._settled, stop_at, peers)
        run = train_for_episodes(
            self.algorithm_class,
            self.env_id,
            self._kwargs(genome),
            seed,
            self.episodes,
            self.env_kwargs,
            stop_early,
        )
        above_best = next((r for r in run.returns if r > self.best), None)
        if stop_at is not None and above_best is not None:
            raise gega.PruningError(
                f"an episode returned {above_best!r} > best={self.best!r}: best is not an upper bound of the returns"
            )
        result = dict(returns=run.returns, steps=run.steps)
        if peers is not None and not run.stopped_early:
            peers.publish(result)  # all of it, for the peers still running
        return gega.Pruned(result) if run.stopped_early else result

    def _kwargs(self, genome: dict[str, float]) -> dict[str, Any]:
        # the constructor arguments of a genome's models
        clashes = sorted(set(genome) & (set(self.fixed_kwargs) | set(RESERVED_KWARGS)))
        if clashes:
            raise ValueError(f"the genome sets {clashes}, which fixed_kwargs or SB3Fitness.run already set")
        return {"verbose": 0, **self.fixed_kwargs, **genome}

    def check(self, genome: dict[str, float]) -> None:
        """
        Make one of the genome's models and learn one step (:func:`~sb3_tocla.tuning.episodes.check_run`):
        a check, before a study, that the algorithm, the env and the fixed arguments make a model that runs.

        :param genome: a genome of the study (e.g. :func:`~sb3_tocla.tuning.search_spaces.middle_genome`)
        :raises Exception: whatever the env or the model raises
        """
        check_run(self.algorithm_class, self.env_id, self._kwargs(genome), env_kwargs=self.env_kwargs)

    def _settled(self, stop_at: float, peers: gega.Peers | None, returns: list[float]) -> bool:
        # whether a run's episodes so far settle its outcome: a bound >= stop_at, or a return above B
        # (which voids the bound, and run() raises); with peers, the bound counts their episodes too,
        # unless one of them returned more than B (that run raises, and no bound holds)
        if max(returns) > self.best:
            return True
        runs = [returns]
        if peers is not None:
            peers.publish(dict(returns=returns))
            theirs = [list(p["returns"]) for p in peers.others()]
            if all(r <= self.best for run in theirs for r in run):
                runs += theirs
        return self.lower_bound(runs) >= stop_at

    def lower_bound(self, returns: list[list[float]]) -> float:
        """
        The bound of :func:`~sb3_tocla.tuning.area_lower_bound` from the episodes run so far.

        :param returns: the returns of each run's episodes so far (runs not started left out)
        :return: a value the genome's fitness is >= (when no return exceeds ``best``)
        """
        return area_lower_bound(returns, self.repeats, self.episodes, self.best)

    def combine(self, results: list[dict[str, Any] | gega.Pruned]) -> float:
        """
        The fitness of a genome from its learning runs (Equ. 16), or a bound of it if some stopped early.

        :param results: the results of the ``repeats`` runs, as :meth:`run` returns them
        :return: :func:`~sb3_tocla.tuning.area_to_best` of the runs, to minimise; when some are
            :class:`gega.Pruned`, :meth:`lower_bound` of all the episodes run
        :raises gega.PruningError: with a pruned run, when a return exceeds ``best``
        """
        returns = [(r.result if isinstance(r, gega.Pruned) else r)["returns"] for r in results]
        if not any(isinstance(r, gega.Pruned) for r in results):
            return area_to_best(returns, self.best)
        if any(r > self.best for run in returns for r in run):
            raise gega.PruningError(f"a return exceeds best={self.best!r}: best is not an upper bound of the returns")
        return self.lower_bound(returns)

    def as_fitness(self) -> gega.FitnessByApproximation:
        """
        The fitness for :func:`gega.run`: ``repeats`` runs of :meth:`run`, combined by :meth:`combine`,
        prunable, the runs of a genome sharing their bounds.
        """
        return gega.FitnessByApproximation(self.run, self.combine, self.repeats, prunable=True, shares_bounds=True)
