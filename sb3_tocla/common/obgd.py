"""ObGD, the overshooting-bounded gradient step, as a torch optimiser for the online updates."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch as th

from sb3_tocla.common.step_bounds import obgd_step_size

__all__ = ["ObGD"]


class ObGD(th.optim.Optimizer):
    """
    The overshooting-bounded step (Elsayed, Vasan and Mahmood, 2024), with optional eligibility traces.

    Unlike a loss-minimising optimiser, its step moves an *output* y toward a target by an error
    delta: the parameters' ``.grad`` must hold grad y (call ``y.backward()``), and
    :meth:`step_toward` takes delta. With trace decay c (gamma * lambda, 0 for none)::

        e <- c e + grad y                       (e = grad y when c = 0)
        M = alpha * kappa * max(abs(delta), 1) * ||e||_1       (L1 norm over every parameter)
        theta <- theta + s * delta * e,  s = alpha / M if M > 1 else alpha

    (:func:`~sb3_tocla.common.step_bounds.obgd_step_size`). For a squared-error loss
    0.5 (target - y)^2 this is a gradient step whose size never lets y overshoot its target to first
    order. The online learners call it (:class:`~sb3_tocla.common.learners.ObGDLearner`); ``step()``
    without an error is refused. The traces are optimiser state: saved and loaded with it.

    :param params: the parameters (one network)
    :param lr: the step size alpha
    :param kappa: the safety factor kappa, > 0 (the reference values: 2 for a critic, 3 for an actor)
    """

    def __init__(self, params: Iterable[th.Tensor] | Iterable[dict[str, Any]], lr: float = 1.0, kappa: float = 2.0) -> None:
        if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not lr > 0.0 or lr == float("inf"):
            raise ValueError(f"lr must be a finite number > 0, got {lr!r}")
        if isinstance(kappa, bool) or not isinstance(kappa, (int, float)) or not kappa > 0.0 or kappa == float("inf"):
            raise ValueError(f"kappa must be a finite number > 0, got {kappa!r}")
        super().__init__(params, dict(lr=float(lr), kappa=float(kappa)))

    def step(self, closure: Any = None) -> None:  # type: ignore[override]
        raise RuntimeError("ObGD steps toward a target: call step_toward(error) after y.backward()")

    @th.no_grad()
    def step_toward(self, error: float, trace_decay: float = 0.0) -> float:
        """
        One bounded step theta <- theta + s * error * e (see the class).

        :param error: delta, the error of the output whose gradient the parameters' ``.grad`` hold
        :param trace_decay: c, the decay of the eligibility trace (0: no trace)
        :return: the step size s taken (of the first parameter group)
        """
        traces = []
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                if trace_decay > 0.0:
                    state = self.state[p]
                    if "trace" not in state:
                        state["trace"] = th.zeros_like(p)
                    trace = state["trace"]
                    trace.mul_(trace_decay).add_(p.grad)
                else:
                    trace = p.grad
                traces.append((group, p, trace))
        if not traces:
            return 0.0
        trace_l1 = float(sum(t.abs().sum() for _, _, t in traces))
        sizes = {}
        for group, p, trace in traces:
            key = id(group)
            if key not in sizes:
                sizes[key] = obgd_step_size(group["lr"], group["kappa"], error, trace_l1)
            p.add_(trace, alpha=sizes[key] * error)
        return next(iter(sizes.values()))

    @th.no_grad()
    def reset_traces(self) -> None:
        """Zero the eligibility traces (at an episode's end)."""
        for state in self.state.values():
            if "trace" in state:
                state["trace"].zero_()
