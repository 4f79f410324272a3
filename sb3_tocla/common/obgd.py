"""ObGD, the overshooting-bounded gradient step, as a torch optimiser for the online updates."""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any

import torch as th

from sb3_tocla.common.step_bounds import obgd_step_size

__all__ = ["ObGD", "check_trace_decay"]


def check_trace_decay(trace_decay: float) -> float:
    """
    A trace decay c as a float, refused outside [0, 1]: below 0 (or NaN) ObGD would silently take no
    trace, above 1 the trace would grow without bound.

    :param trace_decay: c = gamma * lambda, 0 for no trace
    :return: it as a float
    :raises ValueError: if it is not a real number in [0, 1] (a bool is not one)
    """
    if isinstance(trace_decay, bool) or not isinstance(trace_decay, numbers.Real) or not 0.0 <= trace_decay <= 1.0:
        raise ValueError(f"trace_decay must be a number in [0, 1] (gamma * lambda; 0: no trace), got {trace_decay!r}")
    return float(trace_decay)


def _check_positive(name: str, value: Any, zero: bool = False) -> float:
    # zero: 0 is allowed too (a step size of 0 takes no step, as torch's optimisers allow)
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Real)
        or not (0.0 <= value < math.inf if zero else 0.0 < value < math.inf)
    ):
        raise ValueError(f"{name} must be a finite number {'>=' if zero else '>'} 0, got {value!r}")
    return float(value)


def _as_error(error: Any) -> float:
    """
    A non-float error as a float: a number (numpy's too) or a one-element tensor (one device sync,
    which the bound ``max(abs(delta), 1)`` took anyway).
    """
    if isinstance(error, bool) or not isinstance(error, (numbers.Real, th.Tensor)):
        raise ValueError(f"error must be a finite number, got {error!r}: the parameters were left unchanged")
    try:
        return float(error)
    except (TypeError, RuntimeError, ValueError):  # a tensor of several elements
        raise ValueError(f"error must be a finite number, got {error!r}: the parameters were left unchanged") from None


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
    :param lr: the step size alpha, >= 0 (0: no step, as SB3's models loaded only to act have:
        ``load(custom_objects={"learning_rate": 0.0})``)
    :param kappa: the safety factor kappa, > 0 (the reference values: 2 for a critic, 3 for an actor)

    A parameter group's own ``lr`` or ``kappa`` is checked like these.
    """

    def __init__(self, params: Iterable[th.Tensor] | Iterable[dict[str, Any]], lr: float = 1.0, kappa: float = 2.0) -> None:
        super().__init__(params, dict(lr=_check_positive("lr", lr, zero=True), kappa=_check_positive("kappa", kappa)))

    def add_param_group(self, param_group: dict[str, Any]) -> None:
        # torch's constructor adds every group through here too, after setting the defaults
        for name in ("lr", "kappa"):
            if name in param_group:
                param_group[name] = _check_positive(f"a parameter group's {name}", param_group[name], zero=name == "lr")
        super().add_param_group(param_group)

    def step(self, closure: Any = None) -> None:  # type: ignore[override]
        raise RuntimeError("ObGD steps toward a target: call step_toward(error) after y.backward()")

    @th.no_grad()
    def step_toward(self, error: float, trace_decay: float = 0.0) -> float:
        """
        One bounded step theta <- theta + s * error * e (see the class).

        :param error: delta, the error of the output whose gradient the parameters' ``.grad`` hold: a
            finite real number (or a one-element tensor)
        :param trace_decay: c, the decay of the eligibility trace, in [0, 1] (0: no trace)
        :return: the step size s taken (of the first parameter group)
        :raises ValueError: for an error that is not finite or a trace decay outside [0, 1]; the
            parameters and the traces are then left as they were
        """
        # refused before anything is written: a NaN or inf error would turn every parameter NaN
        if type(error) is not float:
            error = _as_error(error)
        if not math.isfinite(error):
            raise ValueError(f"error must be a finite number, got {error!r}: the parameters were left unchanged")
        if type(trace_decay) is not float or not 0.0 <= trace_decay <= 1.0:
            trace_decay = check_trace_decay(trace_decay)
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
