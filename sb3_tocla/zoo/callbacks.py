"""Callbacks for the Zoo's hyper-parameter files (their ``callback`` entry)."""

from __future__ import annotations

import math
import time

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["StopTrainingAfter"]


class StopTrainingAfter(BaseCallback):
    """
    End ``learn()`` once it has run for ``seconds`` of wall-clock time (counted from its first step,
    evaluations included): a run of SB3's algorithms given the wall time of ours, for the
    benchmark's return-against-seconds curves. In a Zoo file::

        callback:
          - sb3_tocla.zoo.callbacks.StopTrainingAfter:
              seconds: 400

    :param seconds: the wall-clock budget, > 0
    :param verbose: 1 prints a line when it stops the run
    """

    def __init__(self, seconds: float, verbose: int = 0) -> None:
        super().__init__(verbose)
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not 0 < seconds < math.inf:
            raise ValueError(f"seconds must be a number of seconds > 0, got {seconds!r}")
        self.seconds = float(seconds)
        self._start: float | None = None

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        assert self._start is not None
        if time.perf_counter() - self._start < self.seconds:
            return True
        if self.verbose:
            print(f"StopTrainingAfter: {self.seconds:g} s reached at {self.num_timesteps} steps")
        return False
