"""
Learning curves on a common axis of environment steps: the pure arithmetic of the comparison with
SB3's algorithms (numpy only, no torch), so that every algorithm is measured by the same rules.

A run is its training episodes in the order they ended: their returns and lengths. With several
environments (the Zoo's A2C uses 4) the episodes of all of them are merged by the time they ended,
and the step count at the end of an episode is the sum of the lengths of the episodes ended so far,
which leaves out the steps of the other environments' unfinished episodes (at most n_envs - 1
episodes' worth).

A run's evaluations are read at a budget of steps (:func:`eval_at`) or of wall-clock seconds
(:func:`eval_within`, with the seconds of each evaluation from :func:`wall_time_at`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "REFERENCE_BIN",
    "RunCurve",
    "binned_returns",
    "eval_at",
    "eval_within",
    "last_bin_return",
    "merge_episodes",
    "return_at",
    "solve_step",
    "training_curve",
    "wall_time_at",
]

#: episodes in the moving average of the training return, as the paper's "last 10 episodes"
WINDOW = 10
#: stream AC(lambda)'s figures: the mean return of the training episodes that end in each bin of this many steps
REFERENCE_BIN = 50_000


class RunCurve:
    """
    One run's training episodes: their returns, lengths and the step count at the end of each.

    :param returns: each episode's return, in the order the episodes ended
    :param lengths: each episode's length in steps, > 0
    """

    def __init__(self, returns: Sequence[float], lengths: Sequence[int]) -> None:
        self.returns = np.asarray(returns, dtype=float)
        self.lengths = np.asarray(lengths, dtype=np.int64)
        if self.returns.shape != self.lengths.shape or self.returns.ndim != 1:
            raise ValueError(
                f"returns and lengths must be flat and of one length, got {self.returns.shape} and {self.lengths.shape}"
            )
        if np.any(self.lengths <= 0):
            raise ValueError("every episode length must be > 0")
        #: the step count when each episode ended
        self.steps = np.cumsum(self.lengths)

    def __len__(self) -> int:
        return len(self.returns)


def merge_episodes(episodes: Sequence[tuple[Sequence[float], Sequence[int], Sequence[float]]]) -> RunCurve:
    """
    Merge the episodes of several environments into one run, by the time each episode ended.

    :param episodes: for each environment, its episodes' (returns, lengths, end times), as SB3's
        ``Monitor`` files record them (columns ``r``, ``l``, ``t``)
    :return: the merged run (a stable sort: episodes that ended at the same time keep the order of
        ``episodes``)
    """
    if not episodes:
        raise ValueError("episodes is empty: a run needs at least one environment's episodes")
    returns = np.concatenate([np.asarray(r, dtype=float) for r, _, _ in episodes])
    lengths = np.concatenate([np.asarray(n, dtype=np.int64) for _, n, _ in episodes])
    times = np.concatenate([np.asarray(t, dtype=float) for _, _, t in episodes])
    order = np.argsort(times, kind="stable")
    return RunCurve(returns[order], lengths[order])


def return_at(run: RunCurve, budget: int, window: int = WINDOW) -> float:
    """
    The training return at a budget of steps: the mean return of the last ``window`` episodes that
    ended within ``budget`` steps (fewer if fewer ended; NaN if none did).

    :param run: the run
    :param budget: the number of environment steps, > 0
    :param window: episodes in the average, >= 1
    :return: the mean return
    """
    if budget <= 0 or window < 1:
        raise ValueError(f"budget must be > 0 and window >= 1, got budget={budget!r}, window={window!r}")
    ended = int(np.searchsorted(run.steps, budget, side="right"))
    if ended == 0:
        return float("nan")
    return float(run.returns[max(0, ended - window) : ended].mean())


def solve_step(run: RunCurve, threshold: float, window: int = WINDOW) -> int | None:
    """
    The step count at which a run is first solved: the end of the first episode after which the mean
    return of the last ``window`` episodes reaches ``threshold``. The window must be full, so no run is
    solved before its ``window``-th episode.

    :param run: the run
    :param threshold: the return that counts as solved (gymnasium's ``reward_threshold``, 90 for
        MountainCarContinuous-v0)
    :param window: episodes in the average, >= 1
    :return: the step count, or None if the run never reaches it
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window!r}")
    if len(run) < window:
        return None
    sums = np.convolve(run.returns, np.ones(window), mode="valid")
    solved = np.flatnonzero(sums / window >= threshold)
    if solved.size == 0:
        return None
    return int(run.steps[solved[0] + window - 1])


def training_curve(run: RunCurve, grid: Sequence[int], window: int = WINDOW) -> np.ndarray:
    """
    :func:`return_at` at every budget of a grid, for plotting runs on one axis of steps.

    :param run: the run
    :param grid: increasing budgets of steps, each > 0
    :param window: episodes in the average, >= 1
    :return: one training return per budget (NaN before the first episode ends)
    """
    return np.array([return_at(run, int(budget), window) for budget in grid])


def eval_at(eval_steps: np.ndarray, eval_returns: np.ndarray, budget: int) -> float:
    """
    The evaluation return at a budget: that of the last evaluation at or before it (NaN if none).

    :param eval_steps: the steps of the evaluations, increasing
    :param eval_returns: the mean return of each evaluation
    :param budget: the steps
    :return: the evaluation return
    """
    within = np.flatnonzero(np.asarray(eval_steps) <= budget)
    return float(np.asarray(eval_returns)[within[-1]]) if within.size else math.nan


def wall_time_at(steps: np.ndarray, monitor_steps: np.ndarray, monitor_times: np.ndarray) -> np.ndarray:
    """
    The wall-clock seconds of a run at given steps, interpolated between its episodes' ends (the
    Monitor file's ``t``, seconds since the env was made, at each episode's cumulative step count).

    :param steps: the steps (the evaluations')
    :param monitor_steps: the cumulative steps at each episode's end
    :param monitor_times: the seconds at each episode's end
    :return: the seconds at each of ``steps``
    """
    return np.interp(steps, np.concatenate([[0], monitor_steps]), np.concatenate([[0.0], monitor_times]))


def eval_within(eval_wall_s: np.ndarray, eval_returns: np.ndarray, seconds: float) -> float:
    """
    The last evaluation a run made within a wall-clock budget (NaN if none).

    :param eval_wall_s: the wall-clock seconds of each evaluation
    :param eval_returns: the mean return of each evaluation
    :param seconds: the budget
    :return: the evaluation return
    """
    within = np.flatnonzero(np.asarray(eval_wall_s) <= seconds)
    return float(eval_returns[within[-1]]) if within.size else math.nan


def binned_returns(run: RunCurve, bin_steps: int = REFERENCE_BIN) -> tuple[np.ndarray, np.ndarray]:
    """
    The mean return of the training episodes that ended in each bin of ``bin_steps`` steps (bin k
    holds the episodes whose last step is in (k * bin_steps, (k + 1) * bin_steps]): stream
    AC(lambda)'s learning curves, which record the exploring policy's episodes, raw reward.

    :param run: the run's training episodes
    :param bin_steps: the steps of a bin, > 0
    :return: each bin's last step, and its mean return (NaN where no episode ended in it), up to the
        bin of the run's last episode
    """
    if bin_steps <= 0:
        raise ValueError(f"bin_steps must be > 0, got {bin_steps}")
    if len(run) == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    bins = (run.steps - 1) // bin_steps
    counts = np.bincount(bins)
    sums = np.bincount(bins, weights=run.returns)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return (np.arange(len(counts)) + 1) * bin_steps, means


def last_bin_return(run: RunCurve, steps: int, bin_steps: int = REFERENCE_BIN) -> float:
    """
    The mean return of the training episodes that ended in the bin of ``bin_steps`` steps ending at
    ``steps`` (in (steps - bin_steps, steps]): stream AC(lambda)'s "final average episodic return"
    read at ``steps``.

    :param run: the run's training episodes
    :param steps: the step count the bin ends at (a multiple of ``bin_steps``), at most the run's last episode's end
    :param bin_steps: the steps of a bin
    :return: the mean return, NaN if no episode ended in the bin
    """
    if steps % bin_steps or steps <= 0:
        raise ValueError(f"steps must be a positive multiple of bin_steps ({bin_steps}), got {steps}")
    if len(run) == 0 or run.steps[-1] < steps - bin_steps:
        last = run.steps[-1] if len(run) else 0
        raise ValueError(f"the run's episodes end at step {last}, before the bin ending at {steps}")
    inside = (run.steps > steps - bin_steps) & (run.steps <= steps)
    return float(run.returns[inside].mean()) if inside.any() else math.nan
