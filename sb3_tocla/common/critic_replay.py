"""The episode-end replay of the CACLA critic that the paper's authors used (numpy only, no torch).

Instead of a TD(0) step at every transition, the transitions (S, R, S', terminal) go into a ring
buffer of the last ``capacity`` of them; at each episode end the critic takes minibatch steps on
transitions drawn with replacement, with targets R + gamma V(S') recomputed from the critic of that
moment. The algorithm (:class:`~sb3_tocla.CACLA`) does the steps; this module only keeps and draws.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TransitionReplay"]


class TransitionReplay:
    """
    A ring buffer of transitions (observation, reward, next observation, terminal).

    :param capacity: how many of the latest transitions it keeps, >= 1
    :param obs_dim: the observation size
    """

    def __init__(self, capacity: int, obs_dim: int) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), dtype=np.float32)
        self.rewards = np.zeros(self.capacity, dtype=np.float64)
        self.terminals = np.zeros(self.capacity, dtype=bool)
        self._next = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(self, obs: np.ndarray, rewards: list[float], next_obs: np.ndarray, terminals: list[bool]) -> None:
        """
        Keep transitions, overwriting the oldest once full.

        :param obs: raw observations S, shape (m, obs_dim)
        :param rewards: R of each transition, length m
        :param next_obs: raw observations S' (the terminal observation at a time-limit end), shape (m, obs_dim)
        :param terminals: whether V(S') counts as 0, length m
        """
        for k in range(len(rewards)):
            slot = self._next
            self.obs[slot] = obs[k]
            self.next_obs[slot] = next_obs[k]
            self.rewards[slot] = rewards[k]
            self.terminals[slot] = terminals[k]
            self._next = (slot + 1) % self.capacity
            self._size = min(self._size + 1, self.capacity)

    def sample(
        self, rng: np.random.Generator, batch_size: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """
        Draw ``batch_size`` transitions with replacement.

        :param rng: the generator to draw with
        :param batch_size: how many transitions to draw
        :return: their observations, rewards, next observations and terminal flags, or None when the buffer is empty
        """
        if self._size == 0:
            return None
        index = rng.integers(0, self._size, size=batch_size)
        return self.obs[index], self.rewards[index], self.next_obs[index], self.terminals[index]
