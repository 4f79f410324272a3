"""A ring buffer of the latest samples, for the episode-end replay of CACLA and TOCLA (numpy only, no torch).

The paper's authors' variant does not learn at every transition: the samples go into a buffer of
the last ``capacity`` of them and, at each episode end, the networks take minibatch steps on samples
drawn with replacement from it (see :class:`~sb3_tocla.CACLA`). This module only keeps and draws.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ReplayBuffer"]


class ReplayBuffer:
    """
    A ring buffer of samples made of named fields, overwriting the oldest once full.

    :param capacity: how many of the latest samples it keeps, >= 1
    :param fields: name -> (shape of one sample's value, dtype), e.g.
        ``{"obs": ((3,), np.float32), "reward": ((), np.float64)}``
    """

    def __init__(self, capacity: int, fields: dict[str, tuple[tuple[int, ...], type]]) -> None:
        self.capacity = int(capacity)
        self.fields = {name: np.zeros((self.capacity, *shape), dtype=dtype) for name, (shape, dtype) in fields.items()}
        self._next = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(self, **values: np.ndarray | list) -> None:
        """
        Keep samples: one array or list per field, all of the same length m.

        :param values: field name -> the m samples' values
        """
        columns = [(self.fields[name], value) for name, value in values.items()]
        for k in range(len(columns[0][1])):
            for storage, value in columns:
                storage[self._next] = value[k]
            self._next = (self._next + 1) % self.capacity
            self._size = min(self._size + 1, self.capacity)

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, np.ndarray] | None:
        """
        Draw ``batch_size`` samples with replacement.

        :param rng: the generator to draw with
        :param batch_size: how many samples to draw
        :return: field name -> the drawn values, or None when the buffer is empty
        """
        if self._size == 0:
            return None
        index = rng.integers(0, self._size, size=batch_size)
        return {name: storage[index] for name, storage in self.fields.items()}
