"""What the online loop logs: its train statistics, gathered at every update and written at each dump."""

from __future__ import annotations

import sys
import time
from collections import deque

import numpy as np
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.utils import safe_mean

__all__ = ["TRAIN_STATS", "TrainLogging", "TrainStats"]

#: the sums the loop gathers between two dumps (the compiled step keeps them in an array, in this order)
TRAIN_STATS = (
    "critic_loss",
    "td_error",
    "positive",
    "samples",
    "actor_loss",
    "actor_steps",
    "learned_std",
    "learned_std_steps",
)


class TrainStats:
    """
    What the step engines count for the logs: the sums of :data:`TRAIN_STATS` since the last dump,
    and the update counters (the number of critic update rounds, and of actor steps).
    """

    def __init__(self) -> None:
        self.sums = dict.fromkeys(TRAIN_STATS, 0.0)
        self.updates = 0
        self.actor_updates = 0

    def count_update(self, critic_loss: float, advantages: list[float]) -> None:
        """
        Count one critic update round.

        :param critic_loss: its loss, the mean of 0.5 delta^2 over the round's samples
        :param advantages: the samples' delta = target - V(S)
        """
        self.updates += 1
        sums = self.sums
        sums["critic_loss"] += critic_loss * len(advantages)
        sums["td_error"] += sum(advantages)
        sums["positive"] += sum(a > 0.0 for a in advantages)
        sums["samples"] += len(advantages)

    def count_actor_step(self, actor_loss: float) -> None:
        """
        Count one actor step.

        :param actor_loss: its loss
        """
        self.actor_updates += 1
        self.sums["actor_loss"] += actor_loss
        self.sums["actor_steps"] += 1

    def count_learned_std(self, mean_std: float) -> None:
        """
        Count one step's learned sigma.

        :param mean_std: the mean of the learned sigma(S) acted with
        """
        self.sums["learned_std"] += mean_std
        self.sums["learned_std_steps"] += 1

    def reset_sums(self) -> None:
        """Start the sums again (after a dump); the counters go on."""
        for name in TRAIN_STATS:
            self.sums[name] = 0.0


class TrainLogging:
    """
    The online loop's logging, a part of :class:`~sb3_tocla.common.online.OnlineActorCritic`: SB3's
    ``rollout/`` and ``time/`` values, and the ``train/`` means of the updates since the last dump.
    """

    _train_stats: TrainStats
    _episode_num: int
    _num_timesteps_at_start: int
    _current_progress_remaining: float
    _logs_update_fraction: bool
    num_timesteps: int
    start_time: int
    ep_info_buffer: deque | None
    ep_success_buffer: deque | None
    exploration_stds: np.ndarray | None
    actor_lr_schedule: Schedule
    critic_lr_schedule: Schedule
    logger: Logger

    def _train_log_extras(self) -> None:
        """Record algorithm-specific ``train/`` values (called when logs are dumped)."""

    @property
    def _n_updates(self) -> int:
        """The number of critic update rounds (SB3's name; ``train/n_updates``)."""
        return self._train_stats.updates

    @_n_updates.setter
    def _n_updates(self, value: int) -> None:
        self._train_stats.updates = value

    @property
    def _n_actor_updates(self) -> int:
        """The number of actor steps."""
        return self._train_stats.actor_updates

    def _count_actor_step(self, actor_loss: float) -> None:
        self._train_stats.count_actor_step(actor_loss)

    def dump_logs(self) -> None:
        """Write the rollout, time and train statistics gathered since the last dump."""
        assert self.ep_info_buffer is not None and self.exploration_stds is not None
        time_elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / time_elapsed)
        self.logger.record("time/episodes", self._episode_num, exclude="tensorboard")
        if len(self.ep_info_buffer) > 0 and len(self.ep_info_buffer[0]) > 0:
            self.logger.record("rollout/ep_rew_mean", safe_mean([ep_info["r"] for ep_info in self.ep_info_buffer]))
            self.logger.record("rollout/ep_len_mean", safe_mean([ep_info["l"] for ep_info in self.ep_info_buffer]))
        if self.ep_success_buffer:
            self.logger.record("rollout/success_rate", safe_mean(self.ep_success_buffer))
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")

        stats = self._train_stats.sums
        if stats["samples"] > 0:
            self.logger.record("train/critic_loss", stats["critic_loss"] / stats["samples"])
            self.logger.record("train/td_error", stats["td_error"] / stats["samples"])
            if self._logs_update_fraction:
                self.logger.record("train/actor_update_fraction", stats["positive"] / stats["samples"])
        if stats["actor_steps"] > 0:
            self.logger.record("train/actor_loss", stats["actor_loss"] / stats["actor_steps"])
        if stats["learned_std_steps"] > 0:  # the mean of the learned sigma(S) acted with
            self.logger.record("train/exploration_std", stats["learned_std"] / stats["learned_std_steps"])
        else:
            self.logger.record("train/exploration_std", float(np.mean(self.exploration_stds)))
        self.logger.record("train/actor_learning_rate", self.actor_lr_schedule(self._current_progress_remaining))
        self.logger.record("train/critic_learning_rate", self.critic_lr_schedule(self._current_progress_remaining))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self._train_log_extras()
        self._train_stats.reset_sums()
        self.logger.dump(step=self.num_timesteps)
