"""Actor rules as per-sample weights on 0.5 ||mu(S) - A||^2: pure numpy, no torch.

Both actor rules of the paper move the mean mu(S) toward the action A that was taken:

- the policy gradient of AC and FAC, -delta * log N(A; mu(S), sigma^2), has the gradient of
  (delta / sigma^2) * 0.5 ||mu(S) - A||^2 with respect to mu;
- CACLA (and TOCLA) take one step on 0.5 ||mu(S) - A||^2 when delta > 0, whatever its size.

So an actor rule is a weight per sample, and the online loop takes one optimiser step on their mean.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["cacla_weight", "cacla_weights", "policy_gradient_weights", "variance_scaled_repeats"]


def policy_gradient_weights(advantages: np.ndarray, stds: np.ndarray) -> np.ndarray:
    """
    Weights of the Gaussian policy gradient: delta / sigma^2.

    :param advantages: delta (TD error or lambda-return advantage) per sample
    :param stds: exploration standard deviation sigma per sample
    :return: one weight per sample
    """
    return advantages / np.square(stds)


def cacla_weight(advantage: float) -> float:
    """
    The CACLA rule on one sample: 1 where delta > 0 (one step toward A, whatever delta's size), else 0.

    The compiled step (:mod:`sb3_tocla.common.fused_step`) runs this function, compiled.

    :param advantage: delta
    :return: the sample's weight
    """
    return 1.0 if advantage > 0.0 else 0.0


def cacla_weights(advantages: np.ndarray) -> np.ndarray:
    """
    Weights of the CACLA rule (:func:`cacla_weight`) on several samples.

    :param advantages: delta per sample
    :return: one weight per sample
    """
    return np.array([cacla_weight(delta) for delta in advantages.tolist()], dtype=np.float64)


def variance_scaled_repeats(advantages: np.ndarray, variance: float, beta: float = 0.001) -> tuple[np.ndarray, float]:
    """
    CACLA+Var (van Hasselt and Wiering, 2007): the number of times the CACLA step is taken.

    For each sample in order, ``var <- (1 - beta) var + beta delta^2``, then a sample with delta > 0
    is repeated ceil(delta / sqrt(var)) times (0 times otherwise).

    :param advantages: delta per sample
    :param variance: the running variance before these samples
    :param beta: the variance's step size
    :return: the repeats per sample and the updated variance
    """
    repeats = np.zeros(len(advantages), dtype=np.int64)
    for i, delta in enumerate(advantages.tolist()):
        variance = (1.0 - beta) * variance + beta * delta * delta
        if delta > 0.0:
            repeats[i] = math.ceil(delta / math.sqrt(variance))
    return repeats, variance
