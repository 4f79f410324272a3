"""The episode-end replay of the CACLA actor that the paper's authors used (numpy only, no torch).

Instead of a step at every transition, the actor's samples (S, A, delta) go into a ring buffer of
the last ``capacity`` of them; at each episode end the actor takes ``gradient_steps`` minibatch
steps, each on ``batch_size`` samples drawn with replacement from the buffer, keeping those with
delta > 0, on the loss MSE(mu(S), A). The algorithm (:class:`~sb3_tocla.CACLA`) does the steps; this
module only keeps and draws the samples.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ActorReplay"]


class ActorReplay:
    """
    A ring buffer of actor samples (observation, action, advantage).

    :param capacity: how many of the latest samples it keeps, >= 1
    :param obs_dim: the observation size
    :param act_dim: the action size
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((self.capacity, act_dim), dtype=np.float32)
        self.advantages = np.zeros(self.capacity, dtype=np.float64)
        self._next = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray) -> None:
        """
        Keep samples, overwriting the oldest once full.

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the actions taken, shape (m, act_dim)
        :param advantages: delta of each sample, shape (m,)
        """
        for k in range(len(advantages)):
            self.obs[self._next] = obs[k]
            self.actions[self._next] = actions[k]
            self.advantages[self._next] = advantages[k]
            self._next = (self._next + 1) % self.capacity
            self._size = min(self._size + 1, self.capacity)

    def sample_positive(self, rng: np.random.Generator, batch_size: int) -> tuple[np.ndarray, np.ndarray] | None:
        """
        Draw ``batch_size`` samples with replacement and keep those with delta > 0.

        :param rng: the generator to draw with
        :param batch_size: how many samples to draw
        :return: their observations and actions, or None when none has delta > 0 (or the buffer is empty)
        """
        if self._size == 0:
            return None
        index = rng.integers(0, self._size, size=batch_size)
        index = index[self.advantages[index] > 0.0]
        if index.size == 0:
            return None
        return self.obs[index], self.actions[index]
