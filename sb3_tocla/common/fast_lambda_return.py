"""The critic targets of :mod:`sb3_tocla.common.lambda_return`, compiled: the same arithmetic on arrays.

A compiled learning step (one numba call per environment step) cannot call the Python estimators,
so these kernels do what :class:`~sb3_tocla.common.lambda_return.OneStepReturn` and
:class:`~sb3_tocla.common.lambda_return.KBoundedLambdaReturn` do, operation for operation and in the
same order (float64, no fast-math, so no fused multiply-adds): the targets are equal bit for bit.
The Python classes stay the reference; ``tests/test_lambda_return.py`` compares both on random
episodes.

The state of one env's K-bounded estimator lives in a :class:`KBoundedState` of plain arrays: the
oldest stack ``front_b``, ``front_a`` (its first ``sizes[0]`` entries, the oldest last), the newest
states' rho in ``back`` (its first ``sizes[1]``, oldest first), the newest stack's composition
``x -> maps[0] + maps[1] x`` and the index of the oldest waiting state ``sizes[2]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from sb3_tocla.common.jit import JIT
from sb3_tocla.common.lambda_return import KBoundedLambdaReturn

__all__ = ["KBoundedState", "kbounded_step", "one_step_target"]


@dataclass
class KBoundedState:
    """
    The arrays of one env's K-bounded lambda-return (see the module's docstring).

    :param front_b: the oldest stack's offsets, float64 (K,)
    :param front_a: the oldest stack's slopes, float64 (K,)
    :param back: the newest states' rho, float64 (K,)
    :param maps: the newest stack's composition (offset, slope), float64 (2,)
    :param sizes: the sizes of the two stacks and the oldest waiting state's index, int64 (3,)
    """

    front_b: np.ndarray
    front_a: np.ndarray
    back: np.ndarray
    maps: np.ndarray
    sizes: np.ndarray

    @classmethod
    def of(cls, estimator: KBoundedLambdaReturn) -> KBoundedState:
        """
        The arrays holding ``estimator``'s current state.

        :param estimator: a Python estimator, at any point of an episode
        :return: its state
        """
        horizon = estimator.horizon
        state = cls(np.zeros(horizon), np.zeros(horizon), np.zeros(horizon), np.zeros(2), np.zeros(3, np.int64))
        for i, (b, a) in enumerate(estimator._front):
            state.front_b[i], state.front_a[i] = b, a
        state.back[: len(estimator._back)] = estimator._back
        state.maps[:] = (estimator._back_b, estimator._back_a)
        state.sizes[:] = (len(estimator._front), len(estimator._back), estimator._oldest)
        return state

    def into(self, estimator: KBoundedLambdaReturn) -> None:
        """
        Put this state into a Python estimator of the same settings.

        :param estimator: the estimator to overwrite
        """
        n_front, n_back, oldest = (int(x) for x in self.sizes)
        estimator._front = [(float(b), float(a)) for b, a in zip(self.front_b[:n_front], self.front_a[:n_front], strict=True)]
        estimator._back = [float(x) for x in self.back[:n_back]]
        estimator._back_b, estimator._back_a = float(self.maps[0]), float(self.maps[1])
        estimator._oldest = oldest


@numba.njit(**JIT)
def one_step_target(reward, next_value, terminated, gamma):  # pragma: no cover - compiled
    """OneStepReturn's target: R + gamma V(S'), with V(S') = 0 when terminated."""
    if terminated:
        next_value = 0.0
    return reward + gamma * next_value


@numba.njit(**JIT)
def _flush(front_b, front_a, back, sizes, decay, last_value, indices, targets, n_ready):  # pragma: no cover - compiled
    """KBoundedLambdaReturn._flush: the targets of every queued state, oldest first, after ``n_ready`` others."""
    n_front, n_back, oldest = sizes[0], sizes[1], sizes[2]
    g = last_value
    # the newest stack's targets, newest first, written in place at the end of the output
    first_newest = n_ready + n_front
    for j in range(n_back - 1, -1, -1):
        g = back[j] + decay * g
        targets[first_newest + j] = g
    for i in range(n_front):
        k = n_front - 1 - i  # the oldest is last
        targets[n_ready + i] = front_b[k] + front_a[k] * g
    total = n_ready + n_front + n_back
    for i in range(n_ready, total):
        indices[i] = oldest + (i - n_ready)
    return total


@numba.njit(**JIT)
def kbounded_step(
    front_b, front_a, back, maps, sizes, reward, next_value, terminated, truncated, decay, value_weight, horizon,
    indices, targets,
):  # fmt: skip  # pragma: no cover - compiled
    """
    KBoundedLambdaReturn.step on the state's arrays: writes the ready ``(index, target)`` pairs,
    oldest first, to ``indices`` and ``targets`` (room for K + 1) and returns how many there are.
    """
    if terminated:
        next_value = 0.0
    rho = reward + value_weight * next_value
    if horizon == 1:
        index = sizes[2]
        sizes[2] = 0 if (terminated or truncated) else index + 1
        indices[0] = index
        targets[0] = rho + decay * next_value
        return 1
    back[sizes[1]] = rho
    sizes[1] += 1
    n_ready = 0
    if sizes[0] + sizes[1] < horizon:
        back_a = maps[1]
        maps[0] += back_a * rho
        maps[1] = back_a * decay
    else:
        if sizes[0] > 0:
            tail = maps[0] + maps[1] * (rho + decay * next_value)
            maps[0] += maps[1] * rho
            maps[1] *= decay
        else:
            # the oldest stack is empty: fold every queued state into it
            b, a = 0.0, 1.0
            for j in range(sizes[1] - 1, -1, -1):
                b = back[j] + decay * b
                a *= decay
                front_b[sizes[0]] = b
                front_a[sizes[0]] = a
                sizes[0] += 1
            sizes[1] = 0
            maps[0], maps[1] = 0.0, 1.0
            tail = next_value
        sizes[0] -= 1
        indices[0] = sizes[2]
        targets[0] = front_b[sizes[0]] + front_a[sizes[0]] * tail
        sizes[2] += 1
        n_ready = 1
    if terminated or truncated:
        n_ready = _flush(front_b, front_a, back, sizes, decay, next_value, indices, targets, n_ready)
        sizes[0], sizes[1], sizes[2] = 0, 0, 0
        maps[0], maps[1] = 0.0, 1.0
    return n_ready
