"""A GEGA fitness that builds a Stable-Baselines3 model from a genome, trains it and scores its learning curve."""

from __future__ import annotations

import importlib
import math
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

import gega
from sb3_tocla.tuning.fitness import area_lower_bound, area_to_best

__all__ = ["ALGORITHMS", "SB3Fitness"]

#: the algorithms known by name, and the module each is imported from when a run needs it
ALGORITHMS: dict[str, str] = {
    "AC": "sb3_tocla",
    "CACLA": "sb3_tocla",
    "FAC": "sb3_tocla",
    "TOCLA": "sb3_tocla",
    "PPO": "stable_baselines3",
    "A2C": "stable_baselines3",
    "SAC": "stable_baselines3",
    "TD3": "stable_baselines3",
    "DDPG": "stable_baselines3",
}

# set by run() itself: neither the fixed arguments nor the genome may give them
_RESERVED = ("policy", "env", "seed", "verbose")

# the bound on learn()'s steps when the env has no time limit: the episode count stops training
_NO_TIME_LIMIT_STEPS = 10**9


def _algorithm_name(algo: str) -> str:
    name = algo.upper()
    if name not in ALGORITHMS:
        raise ValueError(f"algo must be an SB3 algorithm class or one of {sorted(ALGORITHMS)}, got {algo!r}")
    return name


class _EpisodeBudget(BaseCallback):
    """
    Ends ``learn()`` once the run has completed ``episodes`` episodes, or earlier once the episodes
    so far prove, by :func:`~sb3_tocla.tuning.area_lower_bound`, that the genome's fitness cannot
    beat ``stop_at``. It reads the episodes from the Monitor, whatever the algorithm's loop.
    """

    def __init__(self, monitor: Monitor, fitness: SB3Fitness, stop_at: float | None) -> None:
        super().__init__()
        self.monitor = monitor
        self.fitness = fitness
        self.stop_at = stop_at
        self.seen = 0
        self.above_best: float | None = None  # a return above B, seen while pruning
        self.stopped_early = False

    def _on_step(self) -> bool:
        returns = self.monitor.get_episode_rewards()
        if len(returns) == self.seen:  # no episode ended at this step
            return True
        new, self.seen = returns[self.seen :], len(returns)
        if self.stop_at is not None and max(new) > self.fitness.best:
            self.above_best = float(max(new))
            return False
        if self.seen >= self.fitness.episodes:
            return False
        if self.stop_at is not None and self.fitness.lower_bound([returns]) >= self.stop_at:
            self.stopped_early = True
            return False
        return True


class SB3Fitness:
    """
    The fitness of a hyper-parameter genome as the paper computes it (Equ. 16, "fitness by
    approximation"): ``repeats`` learning runs of ``episodes`` episodes each, every run a fresh model
    and env with its own seed, scored by :func:`~sb3_tocla.tuning.area_to_best` of their returns.

    It is prunable (docs/gega.md, "Pruning"): given ``stop_at``, a run ends as soon as its own
    episodes prove the genome's fitness is at least ``stop_at`` (:func:`~sb3_tocla.tuning.area_lower_bound`),
    which is exact as long as no episode's return exceeds ``best``. A run that sees one raises
    :class:`gega.PruningError`, and :func:`gega.run` goes on without pruning.

    The genome's values are constructor arguments of the algorithm (e.g. ``actor_learning_rate``).
    The object holds only names, numbers and dicts, so it pickles to the worker processes of
    :func:`gega.run`; its bound methods :meth:`run` and :meth:`combine` are the ``run`` and
    ``combine`` of :meth:`as_fitness`.

    :param algo: an SB3 algorithm class (``sb3_tocla.TOCLA``, ``stable_baselines3.PPO``, ...) or the
        name of one: ``"AC"``, ``"CACLA"``, ``"FAC"``, ``"TOCLA"``, ``"PPO"``, ``"A2C"``, ``"SAC"``,
        ``"TD3"``, ``"DDPG"`` (imported when a run needs it)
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
        reserved = sorted(set(fixed_kwargs) & set(_RESERVED))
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

    def run(self, genome: dict[str, float], seed: int, stop_at: float | None = None) -> dict[str, Any] | gega.Pruned:
        """
        One learning run: a fresh env and model, trained for exactly ``episodes`` episodes, or fewer
        when ``stop_at`` is given and the episodes so far prove the genome's fitness is >= ``stop_at``.

        :param genome: constructor arguments of the algorithm, gene name -> value
        :param seed: the seed of the model and the env
        :param stop_at: end the run once its episodes prove the fitness is >= this (None: never);
            the episodes it runs are the same as without it
        :return: ``{"returns": [...], "steps": n}``, the return of each episode in order and the
            environment steps it learned from; wrapped in :class:`gega.Pruned` (with fewer than
            ``episodes`` returns) when it stopped early
        :raises gega.PruningError: with ``stop_at``, when an episode's return exceeds ``best``
        """
        clashes = sorted(set(genome) & (set(self.fixed_kwargs) | set(_RESERVED)))
        if clashes:
            raise ValueError(f"the genome sets {clashes}, which fixed_kwargs or SB3Fitness.run already set")
        kwargs = {"device": "cpu", **self.fixed_kwargs, **genome}
        threads = th.get_num_threads()
        # parallel runs share the cores: one torch thread each, not one pool per run fighting the others
        th.set_num_threads(1)
        env = Monitor(gym.make(self.env_id, **self.env_kwargs))
        try:
            model = self.algorithm_class("MlpPolicy", env, seed=seed, verbose=0, **kwargs)
            limit = env.spec.max_episode_steps if env.spec is not None else None
            # the episode count stops training; total_timesteps only bounds it (and scales schedules)
            total = self.episodes * limit if limit else _NO_TIME_LIMIT_STEPS
            budget = _EpisodeBudget(env, self, stop_at)
            model.learn(total_timesteps=total, callback=budget)
            returns = [float(r) for r in env.get_episode_rewards()]
        finally:
            env.close()
            th.set_num_threads(threads)
        if budget.above_best is not None:
            raise gega.PruningError(
                f"an episode returned {budget.above_best!r} > best={self.best!r}: best is not an upper bound of the returns"
            )
        result = dict(returns=returns, steps=int(model.num_timesteps))
        if budget.stopped_early:
            return gega.Pruned(result)
        if len(returns) != self.episodes:
            raise RuntimeError(f"the learning run completed {len(returns)} episodes, not the {self.episodes} asked for")
        return result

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
        """The fitness for :func:`gega.run`: ``repeats`` runs of :meth:`run`, combined by :meth:`combine`, prunable."""
        return gega.FitnessByApproximation(self.run, self.combine, self.repeats, prunable=True)
