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
terminated and the bootstrapped value when it was truncated. Equivalently
G_p = V_p + sum (gamma lambda)^(k-p) delta'_k with delta'_k = R_{k+1} + gamma V_{k+1} - V_k, in
which V_p cancels: that is why the estimator never needs V(S_0).
"""

from __future__ import annotations

import math
from collections import deque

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
    The K-bounded lambda-return of Forward TD(lambda), computed incrementally: O(1) work per step
    and O(K) memory.

    Feed every transition with :meth:`step`; from the K-th step of an episode on, each step makes the
    target of the state observed K steps before ready, and the end of an episode (terminated or
    truncated) makes all the remaining ones ready, oldest first. The estimator then starts a new
    episode by itself.

    Between exact re-synchronisations (every K steps) the running return is shifted by one state
    with ``U <- (U - rho_p) / (gamma lambda)``, which amplifies rounding by up to 1 / eta: all of it
    is kept in float64.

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
        self._decay = self.gamma * self.td_lambda
        self._c_final = self._decay ** (self.horizon - 1)
        self.reset()

    def reset(self) -> None:
        """Forget the current episode (call after an environment reset)."""
        self._rhos: deque[float] = deque()
        self._oldest = 0  # index of the oldest state whose target is not yet handed out
        self._u = 0.0  # the return of the oldest queued state, once ready
        self._u_sync = 0.0  # the return being built for the next re-synchronisation
        self._i = 0
        self._c = 1.0
        self._v_cur = 0.0
        self._ready = False

    def __len__(self) -> int:
        """Number of states waiting for their target."""
        return len(self._rhos)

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
        self._rhos.append(reward + self.gamma * (1.0 - self.td_lambda) * next_value)
        d = reward + self.gamma * next_value - self._v_cur
        self._v_cur = next_value
        if self._i == self.horizon - 1:
            # exact re-sync: U_sync holds the full K-step return of the oldest state
            self._u = self._u_sync
            self._u_sync = next_value
            self._i = 0
            self._c = 1.0
            self._ready = True
        else:
            self._u_sync += self._c * d
            self._i += 1
            self._c *= decay
        ready: list[tuple[int, float]] = []
        if self._ready:
            self._u += self._c_final * d
            ready.append(self._pop())
        if terminated or truncated:
            if not self._ready:
                self._u = self._u_sync
            while self._rhos:
                ready.append(self._pop())
            self.reset()
        return ready

    def _pop(self) -> tuple[int, float]:
        index, target = self._oldest, self._u
        rho = self._rhos.popleft()
        self._oldest += 1
        if self.horizon != 1:
            self._u = (self._u - rho) / self._decay
        return index, target
