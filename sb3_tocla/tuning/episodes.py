"""
One learning run of E episodes, not of a number of steps: the runs that score a genome
(:class:`~sb3_tocla.tuning.SB3Fitness`) and the experiments' learning runs
(:func:`~sb3_tocla.experiments.learn.learning_run`) are both this routine, so that a learning-rate
schedule sees the same progress in both.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

__all__ = ["NO_TIME_LIMIT_STEPS", "EpisodeRun", "check_run", "episode_budget", "train_for_episodes"]

#: the steps of a run whose env has no time limit: far more than any run takes, the episode count stops it
NO_TIME_LIMIT_STEPS = 10**9


def episode_budget(env: gym.Env, episodes: int) -> int:
    """
    The ``total_timesteps`` of a run of ``episodes`` episodes: ``episodes`` times the env's time
    limit, the most steps they can take. The episode count stops the run; this only bounds it and
    scales SB3's schedules, whose remaining progress goes from 1 to 0 over the budget (down to 0
    when every episode runs to the time limit). Without a time limit, :data:`NO_TIME_LIMIT_STEPS`.

    :param env: the run's env
    :param episodes: E, the episodes of the run
    :return: the steps to give ``learn()``
    """
    limit = env.spec.max_episode_steps if env.spec is not None else None
    return episodes * limit if limit else NO_TIME_LIMIT_STEPS


@dataclass(frozen=True)
class EpisodeRun:
    """
    What a learning run of :func:`train_for_episodes` learned from, episode by episode.

    :param returns: the return of each episode, in order
    :param lengths: the steps of each episode
    :param wall_times: the seconds from the start of learning to the end of each episode
    :param steps: the environment steps the model learned from
    :param stopped_early: whether ``stop_early`` ended the run before its last episode
    """

    returns: list[float]
    lengths: list[int]
    wall_times: list[float]
    steps: int
    stopped_early: bool


class _EpisodeCount(BaseCallback):
    """
    Ends ``learn()`` once the run has completed ``episodes`` episodes, or earlier once ``stop_early``
    says so. It reads the episodes from the Monitor, whatever the algorithm's loop.
    """

    def __init__(self, monitor: Monitor, episodes: int, stop_early: Callable[[list[float]], bool] | None) -> None:
        super().__init__()
        self.monitor = monitor
        self.episodes = episodes
        self.stop_early = stop_early
        self.seen = 0
        self.stopped_early = False

    def _on_step(self) -> bool:
        returns = self.monitor.get_episode_rewards()
        if len(returns) == self.seen:  # no episode ended at this step
            return True
        self.seen = len(returns)
        if self.seen >= self.episodes:
            return False
        if self.stop_early is not None and self.stop_early(returns):
            self.stopped_early = True
            return False
        return True


def _model(algorithm_class: type[BaseAlgorithm], env: gym.Env, kwargs: dict[str, Any], seed: int) -> BaseAlgorithm:
    return algorithm_class("MlpPolicy", env, seed=seed, **{"device": "cpu", **kwargs})


def check_run(
    algorithm_class: type[BaseAlgorithm],
    env_id: str,
    kwargs: dict[str, Any],
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
) -> None:
    """
    Make the env and the model of a learning run as :func:`train_for_episodes` does, and learn one
    step (a rollout, for an algorithm that collects one before it stops): a check, before a study
    or an experiment starts, that its arguments make a model that runs, so that a mistake in them
    stops it with the model's own error instead of failing every one of its runs.

    :param algorithm_class: an SB3 algorithm class (ours or SB3's own)
    :param env_id: the gymnasium environment
    :param kwargs: constructor arguments of the model
    :param seed: the seed of the model and the env
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :raises Exception: whatever the env or the model raises
    """
    env = Monitor(gym.make(env_id, **(env_kwargs or {})))
    try:
        _model(algorithm_class, env, kwargs, seed).learn(total_timesteps=1)
    finally:
        env.close()


def train_for_episodes(
    algorithm_class: type[BaseAlgorithm],
    env_id: str,
    kwargs: dict[str, Any],
    seed: int,
    episodes: int,
    env_kwargs: dict[str, Any] | None = None,
    stop_early: Callable[[list[float]], bool] | None = None,
) -> EpisodeRun:
    """
    One learning run: a fresh env and ``MlpPolicy`` model, trained for exactly ``episodes`` episodes
    with ``total_timesteps`` = :func:`episode_budget`, on one torch thread.

    :param algorithm_class: an SB3 algorithm class (ours or SB3's own)
    :param env_id: the gymnasium environment, made anew (in a Monitor)
    :param kwargs: constructor arguments of the model; ``device`` defaults to ``"cpu"``, since
        parallel runs of small networks are faster there
    :param seed: the seed of the model and the env
    :param episodes: E, the episodes to learn for, >= 1
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :param stop_early: called with the returns so far at the end of every episode but the last;
        True ends the run there (None: never)
    :return: the run's episodes
    :raises RuntimeError: when ``learn()`` ended with fewer episodes and ``stop_early`` did not end it
    """
    threads = th.get_num_threads()
    # parallel runs share the cores: one torch thread each, not one pool per run fighting the others
    th.set_num_threads(1)
    env = Monitor(gym.make(env_id, **(env_kwargs or {})))
    try:
        model = _model(algorithm_class, env, kwargs, seed)
        start = time.time() - env.t_start  # Monitor's episode times count from its creation
        counter = _EpisodeCount(env, episodes, stop_early)
        model.learn(total_timesteps=episode_budget(env, episodes), callback=counter)
        run = EpisodeRun(
            returns=[float(r) for r in env.get_episode_rewards()],
            lengths=[int(n) for n in env.get_episode_lengths()],
            wall_times=[t - start for t in env.get_episode_times()],
            steps=int(model.num_timesteps),
            stopped_early=counter.stopped_early,
        )
    finally:
        env.close()
        th.set_num_threads(threads)
    if not run.stopped_early and len(run.returns) != episodes:
        raise RuntimeError(f"the learning run completed {len(run.returns)} episodes, not the {episodes} asked for")
    return run
