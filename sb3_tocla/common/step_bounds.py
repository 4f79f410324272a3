"""The overshooting bound of ObGD's step size: pure arithmetic, no torch.

ObGD (Elsayed, Vasan and Mahmood, 2024) takes theta <- theta + s * delta * e, where delta is the
error of an output y toward its target and e is the trace of grad y (grad y itself when there is
no trace). To first order the step changes y by s * delta * ||e||_2^2; it overshoots the target when
s ||e||_2^2 > 1. ObGD bounds the step with the cheaper, larger M = alpha * kappa * max(abs(delta), 1) * ||e||_1
(kappa > 1 a safety factor) and takes s = alpha / M when M > 1, else alpha. docs/streaming.md
derives the same bound for the forward-view updates of FAC, TOCLA and CACLA.
"""

from __future__ import annotations

__all__ = ["obgd_step_size"]


def obgd_step_size(alpha: float, kappa: float, error: float, trace_l1: float) -> float:
    """
    The overshooting-bounded step size.

    :param alpha: the step size alpha (the learning rate)
    :param kappa: the safety factor kappa
    :param error: the error delta the step multiplies
    :param trace_l1: ||e||_1, summed over all the parameters of the network
    :return: alpha / M if M = alpha * kappa * max(abs(delta), 1) * ||e||_1 exceeds 1, else alpha
    """
    bound = alpha * kappa * max(abs(error), 1.0) * trace_l1
    return alpha / bound if bound > 1.0 else alpha
