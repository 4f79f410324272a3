"""What an online actor-critic algorithm defines: its critic target, its actor rule and its hooks.

A part of :class:`~sb3_tocla.common.online.OnlineActorCritic`. An algorithm (``AC``, ``CACLA``,
``FAC``, ``TOCLA``, ``StreamAC``) subclasses the loop and says here what it is: which return
estimator gives its critic's targets, which actor steps it takes on a round of ready samples (a
weight per sample on 0.5 ||mu(S) - A||^2, or its own update such as the score step), which action
that rule learns from, and what it does with every transition and at every episode end. The step
engines (:mod:`sb3_tocla.common.python_step`, :mod:`sb3_tocla.common.fused_step`) read these
through the :class:`~sb3_tocla.common.step_state.StepState` the loop builds from them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from sb3_tocla.common.learners import Learner
from sb3_tocla.common.step_state import ReturnEstimator, check_finite

__all__ = ["AlgorithmDefinition"]


class AlgorithmDefinition:
    """What an algorithm defines (see the module's docstring), and the actor step its rule takes."""

    _settings: dict[str, Any]
    _learner: Learner | None
    num_timesteps: int

    #: what the actor rule is, the declaration every engine reads: ``"cacla"`` (CACLA, TOCLA: the
    #: steps of :meth:`_actor_rule` toward the executed action, clip(A, low, high); the plain rule is
    #: one step where delta > 0) or ``"score"`` (AC, FAC, StreamAC: one step on
    #: -delta log pi(A | S) with A the sampled action mu(S) + N(0, sigma^2), the learner's ``score_step``)
    _actor_rule_kind: ClassVar[str] = "cacla"
    #: the entropy term's coefficient of the score step
    entropy_coef: float = 0.0

    #: the algorithm's own paper values of the arguments left at None (Table III's learning rates, lambda)
    _paper_defaults: ClassVar[dict[str, Any]] = {}

    def _setting(self, name: str, value: Any) -> Any:
        """The value of argument ``name``: ``value``, or the recipe's where it is None."""
        return self._settings[name] if value is None else value

    def _make_return_estimator(self) -> ReturnEstimator:
        """The critic target of one env: TD(0) or the K-bounded lambda-return."""
        raise NotImplementedError

    def _actor_rule(
        self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray
    ) -> Sequence[np.ndarray]:
        """
        The actor rule: the actor steps to take on samples whose advantage is known.

        Each step is one optimiser step on mean_i w_i 0.5 ||mu(S_i) - A_i||^2 with the weights it is
        given (see :mod:`sb3_tocla.common.actor_rules`); the loop takes them in order.

        :param obs: raw observations of the states S, shape (m, obs_dim)
        :param actions: actions A taken in S (see ``_actor_learns_from``), shape (m, act_dim)
        :param advantages: target - V(S), computed before the critic step, shape (m,)
        :param stds: the exploration sigma under which each A was drawn, shape (m,)
        :return: one weight array of shape (m,) per actor step, none for no step
        """
        raise NotImplementedError

    @property
    def _actor_learns_from(self) -> str:
        """
        The action the actor rule learns from: ``"executed"``, clip(A, low, high) as the env received
        it (the CACLA rule moves toward it), or ``"sampled"``, A = mu(S) + N(0, sigma^2) itself (the
        policy gradient's score: log N(clip(A); mu, sigma^2) has a score whose mean is not zero near the bounds).
        """
        return "sampled" if self._actor_rule_kind == "score" else "executed"

    @property
    def _logs_update_fraction(self) -> bool:
        """Whether ``train/actor_update_fraction`` is logged (the CACLA rule updates only where delta > 0)."""
        return self._actor_rule_kind == "cacla"

    #: whether the critic steps toward each target when it is ready (False: it learns some other
    #: way, such as CACLA's episode-end replay, and the targets only give the advantages)
    _critic_learns_online: bool = True

    def _update_actor(
        self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray, rows: np.ndarray | None
    ) -> None:
        """
        The actor's update on a round of ready samples: the score step (``_actor_rule_kind``
        ``"score"``), or the steps of :meth:`_actor_rule`, in order.

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the actions (see ``_actor_learns_from``), shape (m, act_dim)
        :param advantages: target - V(S), shape (m,)
        :param stds: the scheduled sigma of each sample, shape (m,)
        :param rows: where these states are in this step's actor pass, or None
        """
        if self._actor_rule_kind == "score":
            self._score_update(obs, actions, advantages, stds, rows)
            return
        for weights in self._actor_rule(obs, actions, advantages, stds):
            if self._actor_step(obs, actions, weights, rows):
                rows = None  # the weights moved: the kept pass is stale

    def _score_update(
        self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray, rows: np.ndarray | None
    ) -> None:
        """
        The policy gradient's actor step: one step on -delta log pi(A | S) (- beta sign(delta) H(pi(S))
        where sigma is learned); with a scheduled sigma its gradient is that of (delta / sigma^2)
        0.5 ||mu - A||^2. The samples with delta = 0 have no gradient and are left out.

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the sampled actions, shape (m, act_dim)
        :param advantages: target - V(S), shape (m,)
        :param stds: the scheduled sigma of each sample, shape (m,)
        :param rows: where these states are in this step's actor pass, or None
        """
        assert self._learner is not None
        n_samples = len(advantages)
        if 0.0 in advantages.tolist():  # a list: numpy's all() is slower
            active = np.flatnonzero(advantages)
            if active.size == 0:
                return
            obs, actions, advantages, stds = obs[active], actions[active], advantages[active], stds[active]
            rows = None if rows is None else rows[active]
        actor_loss = self._learner.score_step(obs, actions, advantages, stds, self.entropy_coef, n_samples, rows)
        self._check_finite(math.isfinite(actor_loss), "actor", "its loss is", actor_loss)
        self._count_actor_step(actor_loss)  # type: ignore[attr-defined]

    #: the decay gamma * lambda of the learner's eligibility traces (0: none; StreamAC's are on)
    _trace_decay: float = 0.0

    def _fused_actor_rule(self) -> str | None:
        """
        The actor rule the compiled step (:mod:`sb3_tocla.common.fused_step`) takes: ``_actor_rule_kind``,
        or None where this algorithm's variant of it has no compiled step (the Python loop then does every step).
        """
        return self._actor_rule_kind

    #: whether learn() may use the compiled step where it applies (False: always the Python loop)
    use_fused_step: bool = True

    def _observe_transitions(
        self, obs: np.ndarray, rewards: list[float], next_obs: np.ndarray, terminated: list[bool]
    ) -> None:
        """
        Called with every step's transitions, before any update (for an algorithm that keeps them).

        :param obs: raw observations S, shape (n_envs, obs_dim)
        :param rewards: R of each env
        :param next_obs: S' (the terminal observation where a time limit's end is bootstrapped)
        :param terminated: whether V(S') counts as 0, per env
        """

    def _on_episode_end(self, env_index: int) -> None:
        """
        Called when an episode of env ``env_index`` has ended, after its last updates.

        :param env_index: the env whose episode ended
        """

    def _actor_step(self, obs: np.ndarray, actions: np.ndarray, weights: np.ndarray, rows: np.ndarray | None) -> bool:
        """
        One actor step on mean_i w_i 0.5 ||mu(S_i) - A_i||^2 (samples with w_i = 0 skipped; none
        left: no step, so that Adam's momentum does not move the weights on its own).

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the actions to move toward, shape (m, act_dim)
        :param weights: one weight per sample, shape (m,)
        :param rows: where these states are in this step's actor pass, or None
        :return: whether a step was taken
        """
        assert self._learner is not None
        n_samples = len(weights)
        if 0.0 in weights.tolist():  # a list: numpy's all() costs more than a small update
            active = np.flatnonzero(weights)
            if active.size == 0:
                return False
            obs, actions, weights = obs[active], actions[active], weights[active]
            rows = None if rows is None else rows[active]
        actor_loss = self._learner.actor_step(obs, actions, weights, n_samples, rows)
        self._check_finite(math.isfinite(actor_loss), "actor", "its loss is", actor_loss)
        self._count_actor_step(actor_loss)  # type: ignore[attr-defined]
        return True

    def _check_finite(
        self, finite: bool, network: str, what: str, value: object, step: int | None = None, hint: bool = True
    ) -> None:
        """
        Raise :class:`DivergenceError` unless ``finite``: :func:`~sb3_tocla.common.step_state.check_finite`
        at step ``step`` (default: ``num_timesteps``), for the algorithms' own updates.
        """
        check_finite(finite, network, what, value, self.num_timesteps if step is None else step, hint)
