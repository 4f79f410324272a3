"""The Forward TD(lambda) critic shared by FAC and TOCLA: its parameters and its return estimator."""

from __future__ import annotations

import numpy as np

from sb3_tocla.common.checks import check_integer, check_range
from sb3_tocla.common.lambda_return import KBoundedLambdaReturn
from sb3_tocla.common.lambda_return import return_horizon as derive_return_horizon

__all__ = ["ForwardTDCritic", "resolve_return_horizon"]


def resolve_return_horizon(
    gamma: float, td_lambda: float, return_horizon: int | None, horizon_eta: float, max_return_horizon: int
) -> int:
    """
    Check the Forward TD(lambda) parameters and return the horizon K to use.

    :param gamma: discount factor
    :param td_lambda: lambda, in [0, 1]
    :param return_horizon: K given by the user, or None to derive it from ``horizon_eta``
    :param horizon_eta: cut-off weight of the derived horizon, in (0, 1)
    :param max_return_horizon: cap of the derived horizon, >= 1
    :return: K
    """
    check_range("td_lambda", td_lambda, 0.0, 1.0)
    check_integer("max_return_horizon", max_return_horizon, 1)
    # checked even where K is given: a value that would be refused is never kept silently
    check_range("horizon_eta", horizon_eta, 0.0, 1.0, low_open=True)
    if horizon_eta == 1.0:  # (gamma lambda)^K <= 1 for every K: no horizon to derive
        raise ValueError(f"horizon_eta must be a number in (0.0, 1.0), got {horizon_eta!r}")
    if return_horizon is None:
        return derive_return_horizon(gamma, td_lambda, horizon_eta, int(max_return_horizon))
    if isinstance(return_horizon, (bool, np.bool_)) or not isinstance(return_horizon, (int, np.integer)) or return_horizon < 1:
        raise ValueError(f"return_horizon must be None or an integer >= 1, got {return_horizon!r}")
    if gamma * td_lambda == 0.0 and return_horizon != 1:
        raise ValueError(f"return_horizon must be 1 (or None) when gamma * td_lambda == 0, got {return_horizon!r}")
    return int(return_horizon)


class ForwardTDCritic:
    """
    Mixin of an :class:`~sb3_tocla.common.online.OnlineActorCritic` whose critic learns by Forward
    TD(lambda) (van Seijen, 2016): each state is updated K steps late (or at its episode's end) toward
    its K-bounded lambda-return, :class:`~sb3_tocla.common.lambda_return.KBoundedLambdaReturn`.
    """

    gamma: float

    def _set_forward_td(
        self, td_lambda: float, return_horizon: int | None, horizon_eta: float, max_return_horizon: int
    ) -> None:
        # the constructor's arguments (see FAC and TOCLA), checked; K resolved once
        td_lambda = self._setting("td_lambda", td_lambda)  # type: ignore[attr-defined]
        self.td_lambda = td_lambda
        self.horizon_eta = horizon_eta
        self.max_return_horizon = max_return_horizon
        self.return_horizon = resolve_return_horizon(self.gamma, td_lambda, return_horizon, horizon_eta, max_return_horizon)

    def _make_return_estimator(self) -> KBoundedLambdaReturn:
        # critic target: the K-bounded lambda-return
        return KBoundedLambdaReturn(self.gamma, self.td_lambda, self.return_horizon)

    def _train_log_extras(self) -> None:
        self.logger.record("train/return_horizon", self.return_horizon)  # type: ignore[attr-defined]
