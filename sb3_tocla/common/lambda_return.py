"""Incremental targets for the critic: TD(0) and the K-bounded lambda-return of Forward TD(lambda).

Pure arithmetic on Python floats (float64): no torch, no Stable-Baselines3. One estimator serves one
environment; it is fed every transition of an episode, in order, and hands back the targets of the
states that became ready, as ``(index, target)`` pairs where ``index`` counts the episode's states
from 0 (state ``S_index`` was observed before the ``index``-th transition, counted from 0).

Forward TD(lambda) (van Seijen, 2016) updates each state K steps late, toward its K-bounded
lambda-return. For the state observed at time p, with horizon h = min(p + K, T)::

    rho_k = R_{k+1} + gamma (1 - lambda) V(S_{k+1})
    G_p   = sum_{k=p}^{h-1} (gamma lambda)^(k-p) rho_k + (gamma lambda)^(h-p) V(S_h)

where every V(S_k) is the value computed once, when S_k was observed, V(S_T) = 0 when the episode
terminated and the bootstrapped value when it was truncated. G_p needs no V(S_p), so the estimator
never needs V(S_0).

:class:`KBoundedLambdaReturn` forms each target from these terms with products and sums only, by
backward (Horner) passes ``g <- rho_k + gamma lambda g``: O(1) work per step on average, O(K) at
worst, O(K) memory, and no division by gamma lambda, so the rounding error stays of order K 2^-53
times the sum of the terms' absolute values whatever gamma, lambda and K.
"""

from __future__ import annotations

import math

__all__ = ["KBoundedLambdaReturn", "OneStepReturn", "return_horizon"]


def return_horizon(gamma: float, td_lambda: float, eta: float = 0.01, max_horizon: int = 50) -> int:
    """
    The horizon K of the K-bounded lambda-return: the smallest K with (gamma lambda)^K <= eta,
    capped at ``max_horizon``; K = 1 when gamma lambda = 0 (plain TD(0)).

    :param gamma: discount factor, in [0, 1]
    :param td_lambda: the lambda of TD(lambda), in [0, 1]
    :param eta: the weight below which the tail of the return is cut, in (0, 1)
    :param max_horizon: the largest K allowed, >= 1
    :return: the horizon K, between 1 and ``max_horizon``
    """
    if not 0.0 < eta < 1.0:
        raise ValueError(f"horizon_eta must be in (0, 1), got {eta!r}")
    if max_horizon < 1:
        raise ValueError(f"max_return_horizon must be an integer >= 1, got {max_horizon!r}")
    decay = gamma * td_lambda
    if decay == 0.0:
        return 1
    if decay >= 1.0:
        return max_horizon
    return max(1, min(max_horizon, math.ceil(math.log(eta) / math.log(decay))))


class OneStepReturn:
    """
    The TD(0) target R_{t+1} + gamma V(S_{t+1}) of the state just left, ready at once.

    Same interface as :class:`KBoundedLambdaReturn` (which it equals for lambda = 0), without its
    bookkeeping.

    :param gamma: discount factor
    """

    horizon = 1

    def __init__(self, gamma: float) -> None:
        self.gamma = gamma
        self._index = 0

    def reset(self) -> None:
        """Forget the current episode (call after an environment reset)."""
        self._index = 0

    def step(self, reward: float, next_value: float, terminated: bool, truncated: bool) -> list[tuple[int, float]]:
        """
        Take one transition and return the ready targets.

        :param reward: R_{t+1}
        :param next_value: V(S_{t+1}) computed now; ignored (taken as 0) when ``terminated``
        :param terminated: the episode ended in a terminal state
        :param truncated: the episode was cut by a time limit (the next value is bootstrapped)
        :return: ``[(t, R_{t+1} + gamma V(S_{t+1}))]``
        """
        if terminated:
            next_value = 0.0
        ready = [(self._index, reward + self.gamma * next_value)]
        self._index = 0 if (terminated or truncated) else self._index + 1
        return ready


class KBoundedLambdaReturn:
    """
    The K-bounded lambda-return of Forward TD(lambda), computed incrementally: O(1) work per step on
    average, O(K) at worst, and O(K) memory.

    Feed every transition with :meth:`step`; from the K-th step of an episode on, each step (the one
    that observes S_{p+K}) makes the target of the state S_p ready, and the end of an episode
    (terminated or truncated) makes all the remaining ones ready, oldest first. The estimator then
    starts a new episode by itself.

    With c = gamma lambda, G_p is the composition of the affine maps ``x -> rho_k + c x``,
    k = p .. h-1, applied to V(S_h). The queued states form a queue of two stacks: the newest are
    folded into one map as they arrive; the oldest are kept each with its composition through the
    last of them, built by one backward (Horner) pass when the oldest stack runs empty, once every K
    steps; and an episode end takes one backward pass over the newest. Every target is thus a sum of
    the terms c^(k-p) R_{k+1}, c^(k-p) gamma (1 - lambda) V(S_{k+1}) and c^(h-p) V(S_h), formed with
    products and sums only, never a subtraction of running sums nor a division, so its rounding
    error is of order K 2^-53 times the sum of the terms' absolute values, and as small relative to
    the target itself when the terms do not cancel. All of it is kept in float64.

    :param gamma: discount factor, in [0, 1]
    :param td_lambda: lambda, in [0, 1]
    :param horizon: K, the number of steps after which a state's target is ready (>= 1);
        see :func:`return_horizon`
    """

    def __init__(self, gamma: float, td_lambda: float, horizon: int) -> None:
        if horizon < 1:
            raise ValueError(f"return_horizon must be an integer >= 1, got {horizon!r}")
        if gamma * td_lambda == 0.0 and horizon != 1:
            raise ValueError(f"return_horizon must be 1 when gamma * td_lambda == 0, got {horizon!r}")
        self.gamma = float(gamma)
        self.td_lambda = float(td_lambda)
        self.horizon = int(horizon)
        self._decay = self.gamma * self.td_lambda  # c
        self._value_weight = self.gamma * (1.0 - self.td_lambda)
        self.reset()

    def reset(self) -> None:
        """Forget the current episode (call after an environment reset)."""
        # the oldest queued states, the oldest last: (b, a) such that x -> b + a x is the composition
        # of that state's map through the map of the newest state in this list
        self._front: list[tuple[float, float]] = []
        # the newest queued states' rho, oldest first, and x -> back_b + back_a x, their composition
        self._back: list[float] = []
        self._back_b = 0.0
        self._back_a = 1.0
        self._oldest = 0  # index of the oldest state whose target is not yet handed out

    def __len__(self) -> int:
        """Number of states waiting for their target."""
        return len(self._front) + len(self._back)

    def step(self, reward: float, next_value: float, terminated: bool, truncated: bool) -> list[tuple[int, float]]:
        """
        Take one transition (S_t, A_t, R_{t+1}, S_{t+1}) and return the targets that became ready.

        :param reward: R_{t+1}
        :param next_value: V(S_{t+1}) computed now, with the current weights; ignored (taken as 0)
            when ``terminated``
        :param terminated: the episode ended in a terminal state
        :param truncated: the episode was cut by a time limit (V(S_T) is bootstrapped)
        :return: ``(index, target)`` pairs, oldest first: none, one, or at an episode end every
            state still queued
        """
        if terminated:
            next_value = 0.0
        decay = self._decay
        rho = reward + self._value_weight * next_value
        if self.horizon == 1:
            index = self._oldest
            self._oldest = 0 if (terminated or truncated) else index + 1
            return [(index, rho + decay * next_value)]
        back, front = self._back, self._front
        back.append(rho)
        ready: list[tuple[int, float]] = []
        if len(front) + len(back) < self.horizon:
            back_a = self._back_a
            self._back_b += back_a * rho
            self._back_a = back_a * decay
        else:
            # this step observes S_{p+K} of the oldest state p: G_p = (maps p .. t)(V(S_{t+1}))
            if front:
                tail = self._back_b + self._back_a * (rho + decay * next_value)
                self._back_b += self._back_a * rho
                self._back_a *= decay
            else:
                # the oldest stack is empty: fold all K queued states into it
                b, a = 0.0, 1.0
                for x in reversed(back):
                    b = x + decay * b
                    a *= decay
                    front.append((b, a))
                back.clear()
                self._back_b, self._back_a = 0.0, 1.0
                tail = next_value
            b, a = front.pop()
            ready.append((self._oldest, b + a * tail))
            self._oldest += 1
        if terminated or truncated:
            ready += self._flush(next_value)
            self.reset()
        return ready

    def _flush(self, last_value: float) -> list[tuple[int, float]]:
        """The targets of all queued states, oldest first, with h = T and V(S_T) = ``last_value``."""
        decay = self._decay
        newest = []
        g = last_value
        for rho in reversed(self._back):
            g = rho + decay * g
            newest.append(g)
        # g is now the target of the oldest state of the newest stack, or V(S_T) when it is empty
        targets = [b + a * g for b, a in reversed(self._front)]
        targets += reversed(newest)
        return list(enumerate(targets, start=self._oldest))
