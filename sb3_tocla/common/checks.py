"""Checks of constructor arguments: each refusal names the parameter and what is allowed."""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule

__all__ = ["check_learning_rate", "check_range", "check_spaces"]


def check_spaces(algorithm: str, observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """
    Refuse spaces the algorithms cannot learn with: both must be one-dimensional Boxes, the action
    Box with finite bounds (the actor's mean is squashed into them, and its head is a flat vector).

    :param algorithm: the algorithm's name, for the message
    :param observation_space: the env's observation space
    :param action_space: the env's action space
    """
    if not isinstance(action_space, spaces.Box):
        raise ValueError(f"{algorithm} needs a continuous action space (gymnasium.spaces.Box), got {action_space}")
    if len(action_space.shape) != 1 or not np.all(np.isfinite(action_space.low) & np.isfinite(action_space.high)):
        raise ValueError(f"{algorithm} needs a one-dimensional Box action space with finite bounds, got {action_space}")
    if not (isinstance(observation_space, spaces.Box) and len(observation_space.shape) == 1):
        raise ValueError(f"{algorithm} needs a one-dimensional Box observation space, got {observation_space}")


def check_learning_rate(name: str, value: float | Schedule) -> None:
    """
    Refuse a learning rate (or a schedule's value at the start) that is not a positive finite number.

    :param name: the parameter's name, for the message
    :param value: a float or a schedule of the remaining progress
    """
    start = value(1.0) if callable(value) else value
    if not isinstance(start, (int, float)) or not math.isfinite(start) or start <= 0:
        raise ValueError(f"{name} must be a positive float or a schedule returning one, got {value!r}")


def check_range(name: str, value: float, low: float, high: float, *, low_open: bool = False) -> None:
    """
    Refuse a number outside [low, high] (or (low, high] with ``low_open``).

    :param name: the parameter's name, for the message
    :param value: the value
    :param low: the smallest value allowed
    :param high: the largest value allowed
    :param low_open: whether ``low`` itself is refused
    """
    if not isinstance(value, (int, float)) or not (low < value <= high if low_open else low <= value <= high):
        bracket = "(" if low_open else "["
        raise ValueError(f"{name} must be a number in {bracket}{low}, {high}], got {value!r}")
